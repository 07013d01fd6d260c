"""One schema per input file, declared once (pydantic models): the command line, the Python API and
the notebooks read every file through these, so a bad value gets one message everywhere, naming the
file, the key, what is expected and the value given.

- :mod:`~twomass.core.schema.base`: strict models, quantities with units, :func:`validate`, the message.
- :mod:`~twomass.core.schema.plant`: the plant file, its ``[design]`` and ``[identified]`` tables.
- :mod:`~twomass.core.schema.rig`: the rig file.
- :mod:`~twomass.core.schema.law`: a feedback law file.
- :mod:`~twomass.core.schema.intent`: a profile's record of intent.
- :mod:`~twomass.core.schema.loop_args`: a loop's ``loop_args.json`` (what ``--resume`` continues).
- :mod:`~twomass.core.schema.report`: a report's ``report.json`` (what ``--resume`` finishes).
- :mod:`~twomass.core.schema.runset`: a run set's ``runset.json`` and ``run_NNN.json``.
"""

from twomass.core.schema.base import SchemaError, read_json, read_toml, validate

__all__ = ["SchemaError", "validate", "read_toml", "read_json"]
