"""``summary.md`` and ``summary.json`` from the experiments' results."""
from __future__ import annotations

import json
import math
from pathlib import Path

from .analysis import ExperimentResult


def _number(value: float) -> str:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, int) or float(value).is_integer() and abs(value) > 1:
        return f"{int(value)}"
    return f"{value:.4g}"


def write_summary(results: list[ExperimentResult], output_dir: Path, note: str = "",
                  videos: dict | None = None) -> tuple[Path, Path]:
    """``videos``: experiment number → (video, still) paths (tools/experiments/video.py) or None."""
    videos = videos or {}
    output_dir.mkdir(parents=True, exist_ok=True)
    document = {"passed": all(r.passed for r in results), "note": note, "experiments": []}
    lines = ["# Experiment results", ""]
    if note:
        lines += [note, ""]
    for result in results:
        e = result.experiment
        document["experiments"].append({
            "number": e.number, "key": e.key, "title": e.title, "time_scale": e.time_scale,
            "duration_s": e.duration_s, "recording": result.recording, "passed": result.passed,
            "figures": [str(p) for p in result.figures],
            "criteria": [c.as_dict() for c in result.criteria],
            "video": str(videos[e.number][0]) if videos.get(e.number) else None,
        })
        verdict = "PASS" if result.passed else "FAIL"
        lines += [f"## {e.number}. {e.title} — {verdict}", "",
                  f"Recording `{result.recording}`, {e.duration_s:.1f} s simulated"
                  + (f" (shortened x{e.time_scale:g})" if e.time_scale != 1.0 else "") + ".", "",
                  "| criterion | paper's claim | measured | threshold | verdict |", "|---|---|---|---|---|"]
        for c in result.criteria:
            verdict_c = ("pass" if c.passed else "**fail**") if c.judged else "(info)"
            unit = f" {c.unit}" if c.unit and c.unit not in ("count", "share") else ""
            lines.append(f"| {c.name} | {c.claim} | {_number(c.measured)}{unit} | {_number(c.threshold)}{unit} "
                         f"| {verdict_c} |")
        lines.append("")
        lines += [f"![{p.name}]({p.name})" for p in result.figures] + [""]
        if videos.get(e.number):
            gif = videos[e.number][0]
            lines += [f"Video (2x speed): [{gif.name}]({gif.name})", "", f"![{gif.name}]({gif.name})", ""]
    md = output_dir / "summary.md"
    js = output_dir / "summary.json"
    md.write_text("\n".join(lines))
    js.write_text(json.dumps(document, indent=2, default=float))
    return md, js
