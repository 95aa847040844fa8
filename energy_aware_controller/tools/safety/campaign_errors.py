"""The errors of a safety Monte Carlo campaign."""
from __future__ import annotations


class CampaignError(Exception):
    """A campaign that cannot start or go on: bad input, an unreachable scheduler, a
    report to resume that does not belong to this campaign, a foreign worker."""


class CaseFailed(Exception):
    """A case raised on its worker (a bug, not a safety finding: those are metrics)."""
