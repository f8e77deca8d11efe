"""The library's one error hierarchy. The CLI prints ``str(error)`` on one line; the service maps
each class to an HTTP status in ``api/errors.py``."""

from __future__ import annotations


class GcsPlannerError(Exception):
    """Base of every error the library raises on purpose."""


class ScenarioError(GcsPlannerError, ValueError):
    """A scenario (or another input document) is invalid. ``field`` is the dotted path of the
    offending item, e.g. ``missiles.3.radius``."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}" if field else message)


class TerrainError(GcsPlannerError, ValueError):
    """The terrain was asked for a height where it has none."""


class TerrainAccessError(GcsPlannerError, PermissionError):
    """A terrain file lies outside the directory it must be read from (an absolute path, ``..``
    or a symlink): refused before it is opened."""


class NotFlyable(GcsPlannerError):
    """A result that is not flyable (SPEC §3), or whose scenario gives no geo origin, was to be
    uploaded without force (SPEC §6). ``reasons`` says why, one line each, the headline first."""

    def __init__(self, reasons: list[str]) -> None:
        self.reasons = list(reasons)
        more = len(self.reasons) - 1
        super().__init__(f"not flyable: {self.reasons[0] if self.reasons else 'unknown'}"
                         f"{f' (and {more} more)' if more > 0 else ''}; force the upload to "
                         "send it anyway")


class PlanningError(GcsPlannerError):
    """The planner could not run (not: it ran and found no feasible path; that is a result)."""


class ResultError(GcsPlannerError, ValueError):
    """A result document is malformed or of an unknown version."""


class MissionError(GcsPlannerError, ValueError):
    """A mission could not be built, validated, exported or imported."""


class HomeMismatch(MissionError):
    """The vehicle's home is too far from the mission's planned start to upload it unforced."""


class LinkError(GcsPlannerError):
    """A MAVLink endpoint could not be opened or used."""


class TransferError(GcsPlannerError):
    """A mission transfer (upload, download, clear) did not complete.

    ``result`` is the MAV_MISSION_RESULT name when the vehicle answered with one, ``partial`` is
    true when the vehicle may now hold part of a mission, ``vehicle_holds`` says what an upload
    that failed left on the vehicle once known: ``"previous"`` (its mission before the upload,
    untouched or restored), ``"cleared"`` or ``"partial"`` (unknown: part of the new one)."""

    def __init__(self, message: str, *, result: str | None = None, partial: bool = False,
                 vehicle_holds: str | None = None) -> None:
        self.result = result
        self.partial = partial
        self.vehicle_holds = vehicle_holds
        super().__init__(message)


class TransferTimeout(TransferError):
    """The peer stopped answering within the configured timeout and retries."""


class EndpointNotAllowed(GcsPlannerError, PermissionError):
    """The service's settings do not allow uploads to this endpoint."""


class TransferRejected(TransferError):
    """The vehicle answered with a MAV_MISSION_RESULT other than ACCEPTED (``result`` names it)."""


class VerifyMismatch(TransferError):
    """The mission read back from the vehicle differs from the one uploaded."""


class ClusterError(GcsPlannerError):
    """A Dask cluster could not be used: its scheduler is unreachable, the ``cluster`` extra
    (``distributed``) is not installed, or the cluster lost the work it was given."""
