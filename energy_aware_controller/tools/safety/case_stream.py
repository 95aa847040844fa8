"""The JSON-lines report a campaign streams its cases to, and the header that names the campaign."""
from __future__ import annotations

import json
import logging
import os
from pathlib import Path
from typing import Iterable

from .campaign_errors import CampaignError
from .case_job import CaseJob, describe_settings
from .package_fingerprint import package_fingerprint

STREAM_FORMAT = "eac-safety-monte-carlo-cases/1"
STREAM_FILE = "monte_carlo.cases.jsonl"


class CaseStream:
    """The JSON-lines report of a campaign's cases (see :mod:`.campaign`)."""

    def __init__(self, path: Path, header: dict, resume: bool):
        self.path = Path(path)
        self.header = header
        self.records: dict[tuple[str, int], dict] = {}
        if resume:
            self._load()
            self._file = open(self.path, "a")
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "w")
            self._write(header)

    def _load(self) -> None:
        if not self.path.exists():
            raise CampaignError(f"--resume: there is no report {self.path} to resume")
        data = self.path.read_bytes()
        lines = data.split(b"\n")
        complete = lines[:-1]   # a last line without its newline was cut off mid-write
        if lines[-1]:
            logging.getLogger(__name__).warning(
                "%s: its last line (%d bytes) is incomplete (the run stopped while writing it); "
                "that case runs again", self.path, len(lines[-1]))
            with open(self.path, "r+b") as handle:
                handle.truncate(len(data) - len(lines[-1]))
        if not complete:
            raise CampaignError(f"--resume: {self.path} is empty, it has no header")
        try:
            header = json.loads(complete[0])
        except ValueError as exc:
            raise CampaignError(f"--resume: the first line of {self.path} is not a JSON header: {exc}") from exc
        difference = header_difference(header, self.header)
        if difference:
            raise CampaignError(f"--resume: {self.path} belongs to another campaign: {difference}")
        for number, line in enumerate(complete[1:], start=2):
            try:
                record = json.loads(line)
                key = (record["variant"], int(record["seed"]))
                record["case"]
            except (ValueError, KeyError, TypeError) as exc:
                raise CampaignError(f"--resume: line {number} of {self.path} is not a case record: {exc}") from exc
            self.records.setdefault(key, record)

    def _write(self, record: dict) -> None:
        self._file.write(json.dumps(record) + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def add(self, record: dict) -> bool:
        """Append a finished case; False (and nothing written) when it is there already."""
        key = (record["variant"], int(record["seed"]))
        if key in self.records:
            return False
        self.records[key] = record
        self._write(record)
        return True

    def close(self) -> None:
        self._file.close()


def _flatten(value, prefix: str = "") -> dict:
    if isinstance(value, dict):
        out = {}
        for key, item in value.items():
            out.update(_flatten(item, f"{prefix}.{key}" if prefix else str(key)))
        return out
    return {prefix: value}


def header_difference(found: dict, wanted: dict) -> str:
    """'' when a stream's header ``found`` matches this campaign's ``wanted``; else the
    first differing setting, named, with both values."""
    if found.get("format") != wanted["format"]:
        return f"format {found.get('format')!r}, this campaign writes {wanted['format']!r}"
    if set(found.get("variants", {})) != set(wanted["variants"]):
        return (f"variants {sorted(found.get('variants', {}))}, this campaign runs {sorted(wanted['variants'])} "
                f"(--compare-rate-limit differs)")
    for name, settings in wanted["variants"].items():
        have, want = _flatten(found["variants"][name]), _flatten(settings)
        for key in sorted(set(have) | set(want)):
            if have.get(key, "<absent>") != want.get(key, "<absent>"):
                return (f"variant {name}: setting {key} = {have.get(key, '<absent>')!r} there, "
                        f"{want.get(key, '<absent>')!r} now")
    if found.get("fingerprint") != wanted["fingerprint"]:
        return (f"package fingerprint {found.get('fingerprint')!r} there, {wanted['fingerprint']!r} now "
                f"(the package or a numeric library changed since)")
    return ""


def campaign_header(jobs: Iterable[CaseJob]) -> dict:
    jobs = list(jobs)
    return {"format": STREAM_FORMAT, "fingerprint": package_fingerprint(),
            "variants": {job.variant: describe_settings(job) for job in jobs}}
