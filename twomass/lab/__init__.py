"""The notebooks' shared set-up (:class:`~twomass.lab.notebook.Workspace`) and the widgets."""
