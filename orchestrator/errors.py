"""The errors of iqv-cosim's host side; every one carries a single line that says what is wrong.

* :class:`IqvError` -- the base; the command-line tools print ``str(exc)`` as one line and exit 1.
* :class:`FmuError` -- an FMU file or instance: unusable, missing variable, an error status.
* :class:`PlanError` -- an impossible or ambiguous co-simulation plan (connections, parameters).
* :class:`ScenarioError` -- a bad scenario file, system file, mapping or command-line value.
* :class:`ModelValueError` -- a scenario value the vessel model cannot use (M not positive definite, ...):
  a single run refuses it; a campaign records the case as failed and goes on.
* :class:`OutputError` -- a result file could not be written (full disk, permissions).
"""

from __future__ import annotations


class IqvError(Exception):
    """Base of every error that iqv-cosim reports to its user as one line."""


class FmuError(IqvError):
    """An FMU problem, with a one-line message naming the FMU (``str(exc)``).

    Parameters
    ----------
    message : str
        The one line: which FMU (instance and file), which call or check, and why.
    diverged : bool, optional
        The FMU said that the failure is a divergence (default False).

    Attributes
    ----------
    diverged : bool
        True when the FMU said that the failure is a divergence (a state or output left the finite
        range): it logged the error under :data:`plant_fmu.DIVERGED_LOG_CATEGORY`.
    """

    def __init__(self, message: str, diverged: bool = False) -> None:
        super().__init__(message)
        self.diverged = diverged


class PlanError(IqvError):
    """An impossible or ambiguous connection or parameter plan (raised before anything runs)."""


class ScenarioError(IqvError):
    """A bad scenario, system file, mapping or command-line value (raised before anything runs)."""


class ModelValueError(ScenarioError):
    """A parameter value the vessel model cannot use (the message names the ``--set`` and the check)."""


class OutputError(IqvError):
    """A run's results could not be written (the message names the file and the reason)."""
