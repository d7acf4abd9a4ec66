"""The channels a run records and the columns of ``timeseries.csv``, in a module of their own
so that what reads a results folder (`formctl.results.export`) names them without importing
the compiled kernels."""

#: Columns of timeseries.csv after t, variant, robot (units in the README). The order is the
#: channel order of `formctl.kernels` (C_X … C_PATH), s_ref excepted.
CHANNELS = (
    "x",
    "y",
    "psi",
    "x_ref",
    "y_ref",
    "psi_ref",
    "v",
    "omega",
    "theta_v",
    "theta_omega",
    "m_v",
    "m_omega",
    "F_psi",
    "psi_rate",
    "s_ref",
    "formation_error",
    "path_deviation",
)
COLUMNS = tuple(c for c in CHANNELS if c != "s_ref")
