"""Every input file's schema, tried as a hostile user would (Hypothesis): random values, types and
truncations of each field give either a correct result or one clear refusal naming the file and
the key — never a traceback, never a bad value accepted. And every numeric option of the commands
that take a move, given a value no move can have, is refused in one line before any work."""

from __future__ import annotations

import contextlib
import io
import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from twomass import Parameters, preset
from twomass.core.schema.base import SchemaError, validate
from twomass.core.schema.intent import IntentRecord
from twomass.core.schema.law import LawFile
from twomass.core.schema.loop_args import LoopArgs
from twomass.core.schema.plant import PlantFile
from twomass.core.schema.rig import RigFields
from twomass.core.schema.runset import RunRecord, RunsetRecord
from twomass.rig.config import RigConfig

TABLE1 = preset("table1")

#: Values of every JSON/TOML type, with the numbers a slip or an attack gives.
HOSTILE = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**80), max_value=2**80),
    st.booleans(),
    st.text(max_size=8),
    st.none(),
    st.lists(st.floats(allow_nan=True), max_size=9),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
    st.sampled_from([0, -0.0, 1e-320, 1e300, -1, "1.0", "true", "nan"]),
)

SETTINGS = settings(max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


#: Keys whose bad value breaks a rule between fields, named by that rule (fs >= fc; a law's umax above fs).
CROSS_FIELD = {("runset", "fs"), ("runset", "fc"), ("runset", "params"), ("run", "params"), ("plant", "fc"), ("plant", "fs"), ("law", "fs"), ("law", "fc"), ("law", "umax"), ("intent", "fs"),
               ("intent", "fc"), ("rig", "torque_limit"), ("rig", "volts_per_newton_metre"), ("rig", "units_per_volt")}


def _plant_file() -> dict:
    return {**TABLE1.as_dict(), "name": "t", "design": {"theta_f": 1.0, "umax": 3.8e-3, "T": 1e-3}}


def _law() -> dict:
    return {"law": {"T": 5e-3, "umax": 3.8e-3, "settle": 1.0, "K": [0.04, 0.006, 0.003, 0.003, 1.0, 0.1],
                    "L": [0.5, 0.0, 0.0, 0.05, 45.0, -0.3, 0.5, 0.3], "source": "x"},
            "weights": {"angle": 0.3}, "plant": TABLE1.as_dict()}


def _intent() -> dict:
    return {"format": "twomass-intent/1", "theta_f": 1.0, "umax": 3.8e-3, "umin": 0.0, "T": 1e-3,
            "params": TABLE1.as_dict(), "plant_source": "preset table1", "kind": "nominal"}


CASES = {
    "plant": (PlantFile, _plant_file),
    "rig": (RigFields, lambda: RigConfig().as_dict()),
    "law": (LawFile, _law),
    "intent": (IntentRecord, _intent),
    "loop_args": (LoopArgs, lambda: {"rounds": 2, "repeat": 3, "virtual": "/x.toml", "pause": 0.5}),
    "runset": (RunsetRecord, lambda: {"format": "twomass-runset/1", "name": "n", "source": "s", "created": "c",
                                      "software_version": "0.1.0", "params": TABLE1.as_dict(), "intent": _intent(),
                                      "profile": {"file": "profile.csv", "sha256": "0" * 64, "T": 1e-3, "samples": 9}}),
    "run": (RunRecord, lambda: {"index": 0, "complete": True, "samples": 10, "started": "t", "sha256": "a" * 64}),
}
#: Schemas that keep a writer's own metadata beside their fixed keys (an unknown key is kept, not refused).
OPEN = {"runset", "run"}


def _paths(data, prefix=()):
    """Every (path, value) of nested dicts: the keys a mutation may hit."""
    for key, value in data.items():
        yield (*prefix, key), value
        if isinstance(value, dict):
            yield from _paths(value, (*prefix, key))


def _set(data: dict, path: tuple, value, delete: bool = False) -> dict:
    out = json.loads(json.dumps(data))
    node = out
    for key in path[:-1]:
        node = node[key]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return out


def _finite_numbers(obj) -> bool:
    """Every number in an accepted model is a finite float or int (never a bool read as a number)."""
    if isinstance(obj, dict):
        return all(_finite_numbers(v) for v in obj.values())
    if isinstance(obj, list):
        return all(_finite_numbers(v) for v in obj)
    if isinstance(obj, float):
        return math.isfinite(obj)
    return True


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_valid_example_of_every_schema_is_accepted(name):
    model, example = CASES[name]
    validate(model, example(), name)


@pytest.mark.parametrize("name", sorted(CASES))
@SETTINGS
@given(data=st.data())
def test_a_hostile_value_gives_a_correct_result_or_a_refusal_naming_the_key(name, data):
    model, example = CASES[name]
    base = example()
    paths = [p for p, v in _paths(base) if not isinstance(v, dict)]
    path = data.draw(st.sampled_from(paths), label="key")
    action = data.draw(st.sampled_from(["replace", "delete", "unknown"]), label="action")
    if action == "unknown":
        taken = _keys(base, path) | _declared(model, path)
        path = (*path[:-1], data.draw(st.text(min_size=1, max_size=6).filter(lambda k: k not in taken)))
        mutated = _set(base, path, data.draw(HOSTILE))
    else:
        mutated = _set(base, path, data.draw(HOSTILE, label="value"), delete=action == "delete")
    try:
        checked = validate(model, mutated, f"{name} file F")
    except SchemaError as exc:
        text = str(exc)
        assert text.startswith(f"{name} file F: ") and "\n" not in text
        key = str(path[-1])
        assert key in text or repr(key) in text or (name, key) in CROSS_FIELD, text  # the key it broke
        return
    dumped = checked.model_dump()
    assert _finite_numbers(dumped), dumped
    open_table = name in OPEN and (len(path) == 1 or path[0] == "params")  # the writer's keys, its numbers
    assert action != "unknown" or open_table, f"unknown key {path} accepted"
    if name in ("plant", "law", "intent"):  # what the domain object checks besides is met as well
        fields = dumped["params"] if name == "intent" else dumped["plant"] if name == "law" else dumped
        Parameters(**{k: fields[k] for k in ("J1", "J2", "k", "fc", "fs", "c", "b1")})
    if name == "rig":
        RigConfig(**dumped)


def _declared(model, path: tuple) -> set:
    """The keys the schema declares beside ``path``'s last key (an optional one the example lacks)."""
    for key in path[:-1]:
        annotation = model.model_fields[key].annotation
        model = annotation if isinstance(annotation, type) and hasattr(annotation, "model_fields") else None
        if model is None:
            return set()
    return set(model.model_fields)


def _keys(base: dict, path: tuple) -> set:
    node = base
    for key in path[:-1]:
        node = node[key]
    return set(node)


def _toml(data: dict) -> str:
    """A plain TOML writer for the examples (numbers, text, booleans, lists, one level of tables)."""
    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(v)

    top = [f"{k} = {value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    tables = [f"[{k}]\n" + "\n".join(f"{kk} = {value(vv)}" for kk, vv in v.items())
              for k, v in data.items() if isinstance(v, dict)]
    return "\n".join(top + tables) + "\n"


READERS = {
    "plant": (lambda: _toml(_plant_file()), Parameters.from_toml),
    "rig": (lambda: _toml({"baud": 9600, "timeout": 0.05, "clock": "wall", "torque_limit": 3e-3}), RigConfig.from_toml),
    "law": (lambda: _toml(_law()), lambda p: __import__("twomass.design.feedback", fromlist=["x"]).FeedbackLaw.from_toml(p)),
}


@pytest.mark.parametrize("name", sorted(READERS))
@SETTINGS
@given(cut=st.floats(min_value=0.0, max_value=1.0), junk=st.sampled_from(["", "=", "[", "\x00", "é", " = 1"]))
def test_a_truncated_file_is_read_or_refused_in_one_line_naming_the_file(tmp_path_factory, name, cut, junk):
    text, read = READERS[name]
    full = text()
    path = tmp_path_factory.mktemp("cut") / f"{name}.toml"
    path.write_text(full[: int(cut * len(full))] + junk)
    try:
        read(path)
    except ValueError as exc:
        assert str(path) in str(exc) and "\n" not in str(exc).strip(), str(exc)


def _main(*argv) -> tuple[int, str]:
    from twomass.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:
            code = exc.code
    return code, err.getvalue()


#: A value no quantity of a move can have, for options that must be positive.
NOT_POSITIVE = st.one_of(st.sampled_from(["nan", "inf", "-inf", "0", "-0", "-1", "1e309", "abc", "", "1,2", "true"]),
                         st.floats(max_value=0.0, allow_nan=False).map(repr))

OPTIONS = [
    ("design", "--umax"), ("design", "--T"), ("design", "--J1"), ("design", "--k"),
    ("compare", "--umax"), ("compare", "--T"), ("compare", "--theta"), ("compare", "--J2"),
    ("feedback", "--umax"), ("feedback", "--T"), ("feedback", "--k"),
    ("monte-carlo", "--plants"), ("monte-carlo", "--batch"),
]


@pytest.mark.parametrize("command, option", OPTIONS)
@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(value=NOT_POSITIVE)
def test_a_numeric_option_no_move_can_have_is_refused_in_one_line(command, option, value, profile):
    extra = ["--profile", profile] if command == "monte-carlo" else []
    if command == "monte-carlo" and option != "--plants":
        extra += ["--plants", "10"]
    code, err = _main(command, *extra, option, value)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, (value, err)
    assert any(word in lines[0] for word in NAMES[option]), lines


#: How a refusal names each option: the option itself, or the quantity it sets.
NAMES = {"--umax": ("--umax", "torque limit", "umax"), "--T": ("--T", "T must", "T = "), "--J1": ("J1",),
         "--k": ("k = ", "--k"), "--J2": ("J2",), "--theta": ("--theta", "theta_f"), "--plants": ("--plants",),
         "--batch": ("--batch",)}


@pytest.fixture(scope="module")
def profile(tmp_path_factory):
    """A profile with its intent (a constant torque: what it does is beside the point here)."""
    import numpy as np

    from twomass.design.intent import Intent

    path = tmp_path_factory.mktemp("profile") / "p.csv"
    t = np.arange(200) * 5e-3
    path.write_text("t,u\n" + "".join(f"{a!r},0.003\n" for a in t))
    Intent(1.0, 3.8e-3, 0.0, 5e-3, TABLE1.as_dict(), "preset table1", "nominal").save(path)
    return path
