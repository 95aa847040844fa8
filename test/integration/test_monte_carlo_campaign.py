"""The safety Monte Carlo as a dask.distributed campaign: the same metrics in-process, on
a local cluster of 1 or 2 worker processes and on a "remote" cluster (``dask scheduler``
and ``dask worker`` processes on the loopback); a worker killed mid-run; ``--resume``;
bad input."""
from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from energy_aware_controller.tools.safety import campaign, case_task
from energy_aware_controller.tools.safety.campaign import run_campaign
from energy_aware_controller.tools.safety.campaign_errors import CampaignError, CaseFailed
from energy_aware_controller.tools.safety.campaign_progress import Progress
from energy_aware_controller.tools.safety.case_job import MAIN_VARIANT
from energy_aware_controller.tools.safety.case_stream import STREAM_FILE, CaseStream
from energy_aware_controller.tools.safety.monte_carlo import DEFAULT_SEED
from energy_aware_controller.tools.safety.run_settings import RunSettings
from helpers import wait_until

pytestmark = pytest.mark.integration

SECONDS = 2.5   # the shortest case make_case draws
SEEDS = [DEFAULT_SEED + 1, DEFAULT_SEED + 4, DEFAULT_SEED + 7]
SETTINGS = RunSettings(seconds=SECONDS)
VARIANTS = {MAIN_VARIANT: SETTINGS}
CONDITION_TIMEOUT_S = 120.0   # waits for a condition; normal: a few seconds
DASK = [str(Path(sys.executable).parent / "dask")]   # Dask's own command line, from the venv


def exact(cases) -> str:
    """The per-case metrics as text: equal text = equal bits (floats as repr)."""
    return json.dumps(cases, sort_keys=True)


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class Child:
    """A command in its own process group, output to a log file, stopped by group."""

    def __init__(self, args, log_path: Path):
        self.log_path = log_path
        with open(log_path, "wb") as log:
            self.popen = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                                          env=dict(os.environ, PYTHONUNBUFFERED="1"))

    def output(self) -> str:
        return self.log_path.read_text(errors="replace")

    def kill_group(self, sig=signal.SIGKILL) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.popen.pid, sig)

    def stop(self) -> None:
        for sig in (signal.SIGTERM, signal.SIGKILL):
            if self.popen.poll() is not None:
                break
            self.kill_group(sig)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.popen.wait(timeout=10.0)
        self.kill_group(signal.SIGKILL)   # anything left in its group
        self.popen.wait(timeout=10.0)


class RemoteCluster:
    """``dask scheduler`` and ``dask worker`` processes (no nanny: a killed worker stays
    dead) on 127.0.0.1, each in its own process group, and a client to watch them."""

    def __init__(self, log_dir: Path, workers: int):
        from distributed import Client

        self.port = free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.children: list[Child] = []
        try:
            self.scheduler = self._start(log_dir / "scheduler.log", "scheduler", "--host", "127.0.0.1",
                                         "--port", str(self.port), "--no-dashboard")
            self.workers = [self._start(log_dir / f"worker-{i}.log", "worker", self.address, "--nthreads", "1",
                                        "--no-nanny", "--no-dashboard", "--host", "127.0.0.1",
                                        "--name", f"test-worker-{i}") for i in range(workers)]
            self.client = Client(self.address, timeout=CONDITION_TIMEOUT_S, set_as_default=False)
            self.client.wait_for_workers(workers, timeout=CONDITION_TIMEOUT_S)
        except BaseException:
            self.close()
            raise

    def _start(self, log_path: Path, *args) -> Child:
        child = Child([*DASK, *args], log_path)
        self.children.append(child)
        return child

    def worker_pids(self) -> dict[str, int]:
        return self.client.run(os.getpid)

    def close(self) -> None:
        client = getattr(self, "client", None)
        if client is not None:
            client.close()
        for child in reversed(self.children):
            child.stop()


@pytest.fixture
def remote_cluster(tmp_path):
    cluster = RemoteCluster(tmp_path, workers=2)
    try:
        yield cluster
    finally:
        cluster.close()


def run_cli(args, timeout_s: float = CONDITION_TIMEOUT_S, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "energy_aware_controller.tools.safety.monte_carlo", *args],
                          capture_output=True, text=True, timeout=timeout_s, env={**os.environ, **(env or {})})


def seed_args(seeds) -> list[str]:
    return ["--seeds", *map(str, seeds), "--seconds", str(SECONDS), "--progress-every", "0"]


@pytest.fixture(scope="module")
def in_process(tmp_path_factory):
    """The reference: every seed in this process, one after the other."""
    path = tmp_path_factory.mktemp("in-process") / STREAM_FILE
    return run_campaign(SEEDS, VARIANTS, path, in_process=True, progress_out=io.StringIO())


# ---------------------------------------------------------------------------------- same numbers everywhere
def test_a_local_cluster_of_two_worker_processes_gives_the_in_process_metrics_bit_for_bit(in_process, tmp_path,
                                                                                         monkeypatch):
    from distributed import Client, LocalCluster

    # one case per worker thread in flight: the later seeds are submitted as earlier ones finish
    monkeypatch.setattr(campaign, "MIN_IN_FLIGHT", 1)
    monkeypatch.setattr(campaign, "IN_FLIGHT_PER_THREAD", 1)

    with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0") as cluster, Client(cluster, set_as_default=False) as client:
        result = run_campaign(SEEDS, VARIANTS, tmp_path / STREAM_FILE, client=client, progress_out=io.StringIO())
        built = client.run(lambda: case_task._POOL.built)
        # a case that raises on its worker stops the campaign, naming the case and the error
        bad = tmp_path / "bad.yaml"
        bad.write_text("/**/controller:\n  ros__parameters:\n    energy_limit_j: -1.0\n")
        with pytest.raises(CaseFailed, match=rf"case {SEEDS[0]} \(as_configured\) raised on its worker: ConfigError"):
            run_campaign(SEEDS[:1], {MAIN_VARIANT: replace(SETTINGS, config_file=str(bad))},
                         tmp_path / "bad.jsonl", client=client, progress_out=io.StringIO())
    assert exact(result.cases) == exact(in_process.cases)
    assert result.ran == len(SEEDS) and result.resumed == 0
    workers = {r["worker"] for r in result.records.values()}
    assert workers <= set(built) and len(workers) == 2, (workers, built)   # both took cases
    # each worker process built its runner once, not once per case
    assert all(count <= 1 for count in built.values()), built


def test_the_command_line_on_a_local_cluster_of_one_worker_gives_the_in_process_metrics(in_process, tmp_path):
    done = run_cli([*seed_args(SEEDS), "--workers", "1", "--output", str(tmp_path)])
    assert done.returncode == 0, done.stderr
    report = json.loads((tmp_path / "monte_carlo.json").read_text())
    assert exact(report["cases"]) == exact(in_process.cases[MAIN_VARIANT])
    assert report["campaign"]["where"] == "a local Dask cluster of 1 worker processes"
    assert (tmp_path / "monte_carlo.png").stat().st_size > 0
    assert f"{len(SEEDS)}/{len(SEEDS)} cases" in done.stderr   # progress on stderr
    assert "worst penetration" in done.stderr and "min clearance" in done.stderr


def test_a_remote_cluster_gives_the_in_process_metrics(in_process, remote_cluster, tmp_path):
    done = run_cli([*seed_args(SEEDS), "--scheduler", remote_cluster.address, "--output", str(tmp_path)])
    assert done.returncode == 0, done.stderr
    report = json.loads((tmp_path / "monte_carlo.json").read_text())
    assert exact(report["cases"]) == exact(in_process.cases[MAIN_VARIANT])
    assert report["campaign"]["where"] == f"the Dask cluster at {remote_cluster.address}"
    lines = (tmp_path / STREAM_FILE).read_text().splitlines()
    assert {json.loads(line)["worker"] for line in lines[1:]} <= set(remote_cluster.worker_pids())


# ---------------------------------------------------------------------------------- a worker dies
def test_a_worker_killed_mid_run_loses_no_case_and_counts_none_twice(remote_cluster, tmp_path):
    seeds = list(range(DEFAULT_SEED, DEFAULT_SEED + 12))  # enough that the victim still has work after the first
    reference = run_campaign(seeds, VARIANTS, tmp_path / "reference.jsonl", in_process=True,
                             progress_out=io.StringIO()).cases
    stream = tmp_path / STREAM_FILE
    run = Child([sys.executable, "-m", "energy_aware_controller.tools.safety.monte_carlo", *seed_args(seeds),
                 "--scheduler", remote_cluster.address, "--output", str(tmp_path)], tmp_path / "campaign.log")
    try:
        # cases stream to the report while the campaign runs
        wait_until(lambda: stream.exists() and len(stream.read_text().splitlines()) >= 2, CONDITION_TIMEOUT_S,
                   "the first streamed case", period_s=0.02)
        pids = remote_cluster.worker_pids()
        victim_address, victim_pid = sorted(pids.items())[0]
        victim = next(w for w in remote_cluster.workers if w.popen.pid == victim_pid)
        in_flight = wait_until(lambda: [k for k in remote_cluster.client.processing().get(victim_address, ())
                                        if str(k).startswith("eac-case-")], CONDITION_TIMEOUT_S,
                               "a case on the victim worker", period_s=0.02)
        killed_unix = time.time()
        victim.kill_group()
        victim.popen.wait(timeout=10.0)
        assert run.popen.wait(timeout=CONDITION_TIMEOUT_S) == 0, run.output()
    finally:
        run.stop()
    lines = stream.read_text().splitlines()
    records = [json.loads(line) for line in lines[1:]]
    assert sorted(r["seed"] for r in records) == seeds   # each seed once
    report = json.loads((tmp_path / "monte_carlo.json").read_text())
    assert exact(report["cases"]) == exact(reference[MAIN_VARIANT])
    # the case the victim held was finished by it before it died, or run again elsewhere
    for key in in_flight:
        seed = int(str(key).split("-")[3])
        record = next(r for r in records if r["seed"] == seed)
        assert (record["worker"] != victim_address
                or record["started_unix"] + record["compute_s"] <= killed_unix), (key, record)
    assert any(r["worker"] != victim_address and r["started_unix"] > killed_unix for r in records)


# ---------------------------------------------------------------------------------- resume
def test_resume_runs_only_the_missing_cases_and_ends_with_the_full_metrics(in_process, tmp_path, monkeypatch):
    ran = []
    real = campaign.run_case
    monkeypatch.setattr(campaign, "run_case", lambda job, seed: ran.append(seed) or real(job, seed))
    path = tmp_path / STREAM_FILE
    first = run_campaign(SEEDS[:2], VARIANTS, path, in_process=True, progress_out=io.StringIO())
    assert first.ran == 2
    with open(path, "a") as handle:   # a run stopped while writing its third case
        handle.write('{"variant": "as_configured", "seed": 20207, "case": {"simulated')
    out = io.StringIO()
    resumed = run_campaign(SEEDS, VARIANTS, path, in_process=True, resume=True, progress_out=out)
    assert (resumed.ran, resumed.resumed) == (1, 2)
    assert ran == [*SEEDS[:2], SEEDS[2]]   # the third seed only, once
    assert exact(resumed.cases) == exact(in_process.cases)
    assert "2 of 3 cases are in" in out.getvalue()
    lines = path.read_text().splitlines()
    assert [json.loads(line)["seed"] for line in lines[1:]] == SEEDS   # the cut-off line is gone
    again = run_campaign(SEEDS, VARIANTS, path, in_process=True, resume=True, progress_out=io.StringIO())
    assert (again.ran, again.resumed) == (0, 3) and len(ran) == 3


def test_an_interrupted_campaign_keeps_its_finished_cases_and_resumes_to_the_full_report(in_process, tmp_path):
    stream = tmp_path / STREAM_FILE
    # enough cases that the Ctrl-C after the first one lands while the campaign still runs
    # (~0.7 s of CPU each: several seconds left), the reference seeds among them
    seeds = [*SEEDS, *range(DEFAULT_SEED + 10, DEFAULT_SEED + 17)]
    args = [*seed_args(seeds), "--in-process", "--output", str(tmp_path)]
    run = Child([sys.executable, "-m", "energy_aware_controller.tools.safety.monte_carlo", *args],
                tmp_path / "first.log")
    try:
        wait_until(lambda: stream.exists() and len(stream.read_text().splitlines()) >= 2, CONDITION_TIMEOUT_S,
                   "the first streamed case", period_s=0.02)
        run.popen.send_signal(signal.SIGINT)   # Ctrl-C
        assert run.popen.wait(timeout=CONDITION_TIMEOUT_S) == 130, run.output()
    finally:
        run.stop()
    assert "interrupted; the finished cases are in" in run.output() and "Traceback" not in run.output()
    kept = len(stream.read_text().splitlines()) - 1
    assert 1 <= kept < len(seeds)
    assert not (tmp_path / "monte_carlo.json").exists()
    done = run_cli([*args, "--resume"])
    assert done.returncode == 0, done.stderr
    assert f"{kept} of {len(seeds)} cases are in" in done.stderr, done.stderr
    report = json.loads((tmp_path / "monte_carlo.json").read_text())
    assert [case["seed"] for case in report["cases"]] == seeds
    assert exact([case for case in report["cases"] if case["seed"] in SEEDS]) == exact(in_process.cases[MAIN_VARIANT])
    assert (report["campaign"]["cases_resumed"], report["campaign"]["cases_run"]) == (kept, len(seeds) - kept)


def test_compared_variants_run_as_one_campaign_each_case_under_its_settings(tmp_path):
    from energy_aware_controller.tools.safety.case_runner import run_cases
    from energy_aware_controller.tools.safety.report import run_report
    from energy_aware_controller.tools.safety.shaping_variants import VARIANTS

    report = run_report(SEEDS[:1], SETTINGS, compare=True, stream_path=tmp_path / STREAM_FILE, in_process=True,
                        progress_out=io.StringIO())
    assert set(report["variants"]) == set(VARIANTS)
    for name, changes in VARIANTS.items():
        alone = json.loads(json.dumps(run_cases(SEEDS[:1], replace(SETTINGS, **changes))))
        assert exact(report["variants"][name]["cases"]) == exact(alone), name
    records = [json.loads(line) for line in (tmp_path / STREAM_FILE).read_text().splitlines()[1:]]
    assert sorted(r["variant"] for r in records) == sorted([MAIN_VARIANT, *VARIANTS])


def test_resume_refuses_a_report_of_other_settings_naming_the_setting(tmp_path):
    run_campaign(SEEDS[:1], VARIANTS, tmp_path / STREAM_FILE, in_process=True, progress_out=io.StringIO())
    done = run_cli(["--seeds", str(SEEDS[0]), "--seconds", "3.0", "--in-process", "--resume",
                    "--output", str(tmp_path)])
    assert done.returncode == 2, done.stderr
    assert "setting seconds = 2.5 there, 3.0 now" in done.stderr, done.stderr
    assert "Traceback" not in done.stderr
    with pytest.raises(CampaignError, match="--compare-rate-limit differs"):
        run_campaign(SEEDS[:1], {MAIN_VARIANT: SETTINGS, "rate_limit_off": SETTINGS}, tmp_path / STREAM_FILE,
                     in_process=True, resume=True, progress_out=io.StringIO())
    with pytest.raises(CampaignError, match="no report"):
        run_campaign(SEEDS[:1], VARIANTS, tmp_path / "absent.jsonl", in_process=True, resume=True)


# ---------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("given_by", ["--scheduler", "DASK_SCHEDULER_ADDRESS"])
def test_an_unreachable_scheduler_is_a_clear_error_within_the_timeout(tmp_path, given_by):
    address = f"tcp://127.0.0.1:{free_port()}"
    args, env = ([given_by, address], None) if given_by == "--scheduler" else ([], {given_by: address})
    done = run_cli([*seed_args(SEEDS[:1]), *args, "--connect-timeout", "2", "--output", str(tmp_path)],
                   timeout_s=60.0, env=env)
    assert done.returncode == 2, done.stderr
    assert f"cannot reach the Dask scheduler at '{address}' within 2 s" in done.stderr, done.stderr
    assert "Traceback" not in done.stderr


def test_workers_and_a_scheduler_address_from_the_environment_are_refused_together(tmp_path):
    done = run_cli([*seed_args(SEEDS[:1]), "--workers", "2", "--output", str(tmp_path)], timeout_s=60.0,
                   env={"DASK_SCHEDULER_ADDRESS": "tcp://127.0.0.1:8786"})
    assert done.returncode == 2, done.stderr
    assert "--workers sizes a local cluster, but DASK_SCHEDULER_ADDRESS" in done.stderr, done.stderr


def test_a_bad_controller_config_is_refused_before_any_worker_starts(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**/controller:\n  ros__parameters:\n    energy_limit_j: -1.0\n")
    done = run_cli([*seed_args(SEEDS[:1]), "--config", str(bad), "--scheduler", f"tcp://127.0.0.1:{free_port()}",
                    "--output", str(tmp_path)], timeout_s=60.0)
    assert done.returncode == 2, done.stderr
    assert "energy_limit_j" in done.stderr and "Dask" not in done.stderr, done.stderr
    assert not (tmp_path / STREAM_FILE).exists()


def test_a_malformed_scheduler_address_is_named(tmp_path):
    done = run_cli([*seed_args(SEEDS[:1]), "--scheduler", "tcp://:8786", "--output", str(tmp_path)], timeout_s=60.0)
    assert done.returncode == 2, done.stderr
    assert "'tcp://:8786' is not a Dask scheduler address" in done.stderr, done.stderr
    assert "Traceback" not in done.stderr


def test_a_scheduler_without_workers_is_a_clear_error_within_the_timeout(tmp_path):
    port = free_port()
    scheduler = Child([*DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                      tmp_path / "scheduler.log")
    try:
        wait_until(lambda: "Scheduler at:" in scheduler.output(), CONDITION_TIMEOUT_S, "the scheduler to listen",
                   period_s=0.02)
        done = run_cli([*seed_args(SEEDS[:1]), "--scheduler", f"tcp://127.0.0.1:{port}", "--connect-timeout", "2",
                        "--output", str(tmp_path)], timeout_s=60.0)
    finally:
        scheduler.stop()
    assert done.returncode == 2, done.stderr
    assert f"the Dask scheduler at tcp://127.0.0.1:{port} has no worker after 2 s" in done.stderr, done.stderr
    assert "Traceback" not in done.stderr


def test_a_worker_of_another_package_version_stops_the_campaign(tmp_path, monkeypatch):
    real = campaign.run_case

    def foreign(job, seed):
        return {**real(job, seed), "fingerprint": "0123456789abcdef", "worker": "tcp://10.0.0.9:4242"}

    monkeypatch.setattr(campaign, "run_case", foreign)
    with pytest.raises(CampaignError, match="worker tcp://10.0.0.9:4242 runs another version"):
        run_campaign(SEEDS[:1], VARIANTS, tmp_path / STREAM_FILE, in_process=True, progress_out=io.StringIO())
    assert len((tmp_path / STREAM_FILE).read_text().splitlines()) == 1   # nothing but the header


def test_progress_reports_cases_rate_and_the_worst_so_far():
    now = [0.0]
    out = io.StringIO()
    progress = Progress(total=4, every_s=5.0, out=out, clock=lambda: now[0])

    def record(seed, penetration_m, clearance_m):
        return {"variant": MAIN_VARIANT, "seed": seed,
                "case": {"penetration_m": {"C1": 0.0, "C3": penetration_m},
                         "clearance_m": {"C1": 0.2, "C3": clearance_m}}}

    progress.add_resumed(record(1, 0.0, 0.05))
    now[0] = 2.0
    progress.add(record(2, 0.0012, -0.0012))
    assert out.getvalue() == ""   # less than every_s since the start
    now[0] = 6.0
    progress.add(record(3, 0.0, None))
    line = out.getvalue().strip()
    assert line.startswith("[campaign] 3/4 cases (1 from the report), 0.33 cases/s, 3 s left;"), line
    assert "worst penetration 1.20 mm (C3, seed 2)" in line and "min clearance -1.20 mm (C3, seed 2)" in line
    now[0] = 7.0
    progress.add(record(4, 0.0, 0.1))   # the last case always prints
    assert out.getvalue().strip().splitlines()[-1].startswith("[campaign] 4/4 cases")


def test_a_stream_keeps_each_case_once(tmp_path):
    stream = CaseStream(tmp_path / STREAM_FILE, {"format": "x"}, resume=False)
    record = {"variant": MAIN_VARIANT, "seed": 5, "case": {}}
    assert stream.add(record) and not stream.add(dict(record))
    stream.close()
    assert len((tmp_path / STREAM_FILE).read_text().splitlines()) == 2
