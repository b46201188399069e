"""The campaign's error types; the CLI prints either as one line and exits with status 2."""

from __future__ import annotations

from ..errors import SystemFileError, UavCosimError


class CampaignSpecError(SystemFileError):
    """A malformed campaign spec; the message names the file and the key."""


class CampaignError(UavCosimError):
    """A campaign that cannot start or resume (results folder, cluster, FMUs)."""
