"""What a worker needs to run the cases of one variant of a campaign."""
from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path

from .campaign_errors import CampaignError
from .run_settings import RunSettings

MAIN_VARIANT = "as_configured"


@dataclass(frozen=True)
class CaseJob:
    """What a worker needs to run the cases of one variant: the settings, and the text of
    the controller YAML when it is not the packaged one (a remote worker may not have the
    client's file), written to a file on the worker named after its hash."""

    variant: str
    settings: RunSettings
    config_text: str | None

    @property
    def key(self) -> str:
        return json.dumps({"settings": asdict(self.settings), "config": self.config_text}, sort_keys=True,
                          default=repr)


def make_job(variant: str, settings: RunSettings) -> CaseJob:
    """The :class:`CaseJob` of ``settings``, with the controller YAML's text read here.

    Raises:
        CampaignError: the YAML cannot be read.
    """
    text = None
    if settings.config_file:
        try:
            text = Path(settings.config_file).read_text()
        except OSError as exc:
            raise CampaignError(f"cannot read the controller config {settings.config_file!r}: {exc}") from exc
    return CaseJob(variant, settings, text)


def describe_settings(job: CaseJob) -> dict:
    """JSON-ready settings of a variant as the stream header records them: the YAML as
    given (empty: the packaged one) and the sha256 of its text."""
    text = job.config_text if job.config_text is not None else job.settings.resolved_config().read_text()
    return {**json.loads(json.dumps(asdict(job.settings), default=repr)),
            "config_sha256": hashlib.sha256(text.encode()).hexdigest()}
