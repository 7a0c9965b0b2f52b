"""Red team, campaign store (issue 22): a campaign never loses or corrupts a row, and follows no planted link.

Each test failed on the code of issue 22 (f6d82aa) and checks the behaviour the issue asks for:

* a torn last row of the journal is not glued to the next row on resume; resume is exact (no case run
  twice, none lost); a row counts as finished only when it is complete;
* a full disk during a campaign: one line, the cluster's scratch folder removed, an exact resume; with
  ``--keep-timeseries`` the good cases do not become finished "failed" rows that a resume skips;
* a symlink planted in the campaign folder (cases.jsonl, results.*, INCOMPLETE, campaign.json,
  campaign.toml, the lock file, plots/, cases/, cases/<key>/) changes nothing outside the folder;
* ``0.0`` and ``-0.0`` are one scenario.
"""

from __future__ import annotations

import json
import os

import pytest
from redteam_util import assert_one_line, limit_file_size, run, sweep_cmd, tree, wait_for

from orchestrator.campaign import Campaign, make_factor, run_campaign
from orchestrator.campaign.expand import expand
from orchestrator.campaign.factors import CampaignError
from orchestrator.campaign.spec import load_campaign
from orchestrator.campaign.store import load_rows
from orchestrator.errors import IqvError
from orchestrator.model.scenario import Scenario


def _camp(n: int = 3) -> Campaign:
    return Campaign(base=Scenario(t_final=1.0), factors=[make_factor("x0.psi", [0.1 * i for i in range(n)])],
                    engine="inprocess")


# 1. the journal: torn rows, exact resume


@pytest.mark.parametrize("cut", ["in the last row", "before the last newline"])
def test_a_torn_last_row_is_not_glued_to_the_next_one_and_the_resume_is_exact(client, tmp_path, cut):
    out, camp = tmp_path / "c", _camp(3)
    run_campaign(camp, out, client=client)
    keys = set(load_rows(out))
    assert len(keys) == 3
    path = out / "cases.jsonl"
    rows = path.read_bytes().splitlines(keepends=True)
    if cut == "in the last row":       # a full disk cut the third row half-way
        path.write_bytes(b"".join(rows[:2]) + rows[2][: len(rows[2]) // 2])
    else:                              # the second row whole but its newline lost, the third not written
        path.write_bytes(rows[0] + rows[1].rstrip(b"\n"))
    ran: list = []
    table = run_campaign(camp, out, client=client, on_row=ran.append)
    assert len(table) == 3 and (table["status"] == "ok").all()
    kept = load_rows(out)
    # was: the resume's row was appended to the fragment, so the file held 2 readable rows for a complete table
    assert set(kept) == keys, f"{len(kept)} of 3 rows readable after the resume"
    again: list = []
    run_campaign(camp, out, client=client, on_row=again.append)
    assert again == [], f"the next run repeated {len(again)} case(s)"


def test_a_row_that_is_not_complete_does_not_count_as_finished(client, tmp_path):
    out, camp = tmp_path / "c", _camp(2)
    run_campaign(camp, out, client=client)
    path = out / "cases.jsonl"
    rows = path.read_text().splitlines()
    last = json.loads(rows[-1])
    path.write_text("\n".join(rows[:-1] + [json.dumps({"key": last["key"]})]) + "\n")   # a key and nothing else
    ran: list = []
    table = run_campaign(camp, out, client=client, on_row=ran.append)
    # was: counted finished (no status, no metrics) and never run again; the table's row had status NaN
    assert [r["key"] for r in ran] == [last["key"]]
    assert (table["status"] == "ok").all()


# 2. a full disk during a campaign (RLIMIT_FSIZE: the kernel refuses a file beyond the limit with EFBIG)

FULL_DISK_CASES = 12


@pytest.fixture(scope="module")
def full_disk(tmp_path_factory, fmus):
    """One in-process campaign of 12 cases whose files may not grow beyond 8 KiB (the journal fills up at the
    third row): (result, folder, TMPDIR)."""
    tmp = tmp_path_factory.mktemp("full_disk")
    out = tmp / "camp"
    res = run(sweep_cmd("--engine", "inprocess", "--t-final", "1", "--vary", f"x0.psi=0:1:{FULL_DISK_CASES}",
                        "--workers", "1", "--out", str(out), "-q", "--no-plots"), tmp, timeout=120,
              preexec=limit_file_size(8192))
    return res, out, tmp


def test_a_full_disk_during_a_campaign_is_one_line(full_disk):
    res, _, _ = full_disk
    # was: "OSError: [Errno 27] File too large" plus 2 lines of leaked-semaphore warnings
    assert_one_line(res, 1, "iqv-sweep: error: ", "File too large")


def test_a_full_disk_during_a_campaign_leaves_no_scratch_folder(full_disk):
    _, _, tmp = full_disk
    try:   # the workers' nannies may take a moment to go
        wait_for(lambda: tree(tmp / "tmp") == [], 5, what="TMPDIR emptied")
    except AssertionError:
        pass
    # was: iqv_sweep_* (Dask's scratch space) left behind: the writer's close raised first, the cluster was never closed
    assert tree(tmp / "tmp") == []


def test_the_resume_after_a_full_disk_is_exact(full_disk, client):
    _, out, _ = full_disk
    before = set(load_rows(out))
    ran: list = []
    same = Campaign(base=Scenario(t_final=1.0), factors=[make_factor("x0.psi", f"0:1:{FULL_DISK_CASES}")],
                    engine="inprocess")                          # the command line's campaign, resumed
    table = run_campaign(same, out, client=client, on_row=ran.append)
    assert len(table) == FULL_DISK_CASES
    after = load_rows(out)
    # was: the resume appended its first row to the torn one: 11 of 12 rows readable, one case to repeat
    assert len(after) == FULL_DISK_CASES, f"{len(after)} of {FULL_DISK_CASES} rows readable after the resume"
    assert len(ran) == FULL_DISK_CASES - len(before) and not before & {r["key"] for r in ran}
    assert all(r.get("status") == "ok" for r in after.values())


def test_a_full_disk_while_keeping_timeseries_does_not_finish_good_cases_as_failed(client, tmp_path):
    # 400 KiB: the FMUs' members (at most 350 kB) unpack, a 40 s time series (about 0.55 MB) does not
    out = tmp_path / "camp"
    run(sweep_cmd("--t-final", "40", "--vary", "x0.psi=0,1", "--workers", "1", "--keep-timeseries", "--out",
                  str(out), "-q", "--no-plots"), tmp_path, timeout=120, preexec=limit_file_size(400 * 1024))
    same = Campaign(base=Scenario(t_final=40.0), factors=[make_factor("x0.psi", [0.0, 1.0])], keep_timeseries=True)
    run_campaign(same, out, client=client)                      # the disk has room again: resume
    rows = load_rows(out)
    # was: both rows "failed, fmu-error: cannot write .../timeseries.csv: File too large", skipped by the resume
    assert sorted(r["status"] for r in rows.values()) == ["ok", "ok"], \
        [(r["status"], r.get("reason"), r.get("error")) for r in rows.values()]


# 3. symlinks planted in the campaign folder

TOML = '[base]\nt_final = 1.0\n[campaign]\nengine = "inprocess"\n[factors]\n"x0.psi" = [0.0, 1.0]\n'
FILES = ["cases.jsonl", "results.csv", "results.parquet", "INCOMPLETE", "campaign.json", "campaign.toml"]


def _refused_naming(exc: BaseException, name: str) -> None:
    assert isinstance(exc, IqvError), f"{type(exc).__name__}: {exc}"
    assert name in str(exc) and len(str(exc).splitlines()) == 1, str(exc)


@pytest.mark.parametrize("name", FILES)
def test_a_link_planted_for_a_file_of_the_folder_changes_nothing_outside(client, tmp_path, name):
    toml = tmp_path / "c.toml"
    toml.write_text(TOML)
    out = tmp_path / "study"
    run_campaign(load_campaign(toml), out, client=client)          # a finished study (shared, downloaded, ...)
    victim = tmp_path / "outside" / f"victim-{name}"
    victim.parent.mkdir()
    victim.write_text("{}\n")                                       # valid JSON: also passes for a manifest
    (out / name).unlink(missing_ok=True)
    os.symlink(victim, out / name)
    try:
        run_campaign(load_campaign(toml), out, client=client)
    except Exception as exc:  # noqa: BLE001  (a refusal is fine if it is one line naming the link)
        _refused_naming(exc, name)
    # was: written through the link (cases.jsonl: 2 rows appended; results.*, campaign.json, campaign.toml,
    # INCOMPLETE: replaced)
    assert victim.read_bytes() == b"{}\n", f"{victim.name} was written through {name}: {victim.read_bytes()[:80]!r}"


def test_a_dangling_link_for_the_lock_file_creates_nothing_outside(client, tmp_path):
    out = tmp_path / "study"
    out.mkdir()
    target = tmp_path / "outside" / "created"
    target.parent.mkdir()
    os.symlink(target, out / ".iqv-run.lock")
    try:
        run_campaign(_camp(2), out, client=client)
    except Exception as exc:  # noqa: BLE001
        _refused_naming(exc, ".iqv-run.lock")
    assert not target.exists(), "the lock was created through the link, outside the folder"   # was: created


def test_a_dangling_link_for_iqv_cosims_lock_file_creates_nothing_outside(tmp_path):
    from orchestrator.cosim.outputs import RunFolder

    out = tmp_path / "run"
    out.mkdir()
    target = tmp_path / "outside" / "created"
    target.parent.mkdir()
    os.symlink(target, out / ".iqv-run.lock")
    try:
        RunFolder(out).claim().release()
    except Exception as exc:  # noqa: BLE001
        _refused_naming(exc, ".iqv-run.lock")
    # was: os.open(lock, O_RDWR | O_CREAT) followed the link and created the file outside the run folder
    assert not target.exists(), "iqv-cosim's lock was created through the link, outside its run folder"


@pytest.mark.parametrize("where", ["cases", "cases/<key>"])
def test_a_link_planted_for_a_kept_run_folder_changes_nothing_outside(client, tmp_path, where):
    camp = Campaign(base=Scenario(t_final=1.0), factors=[make_factor("x0.psi", [0.0])], keep_timeseries=True)
    key = expand(camp)[0].label                 # deterministic: it can be planted in advance
    out = tmp_path / "study"
    (out / "cases").mkdir(parents=True)
    victim = tmp_path / "outside" / "home"
    victim.mkdir(parents=True)
    (victim / "thesis.tex").write_text("mine\n")
    if where == "cases":
        (out / "cases").rmdir()
        os.symlink(victim, out / "cases")
    else:
        os.symlink(victim, out / "cases" / key)
    try:
        run_campaign(camp, out, client=client)
    except Exception as exc:  # noqa: BLE001
        _refused_naming(exc, "cases")
    # was: timeseries.csv, metrics.json, manifest.json (or the whole <key>/ folder) written into the victim
    assert tree(victim) == ["thesis.tex"], tree(victim)
    assert (victim / "thesis.tex").read_text() == "mine\n"


def test_a_link_planted_for_the_plots_folder_changes_nothing_outside(client, tmp_path):
    from orchestrator.campaign.plot import plot_campaign

    out = tmp_path / "study"
    run_campaign(_camp(2), out, client=client)
    victim = tmp_path / "outside"
    victim.mkdir()
    os.symlink(victim, out / "plots")
    try:
        plot_campaign(out)
    except Exception as exc:  # noqa: BLE001
        _refused_naming(exc, "plots")
    assert tree(victim) == [], tree(victim)          # was: RMS_e.png and MIAC_tau.png written there


# 4. case identity


def test_zero_and_minus_zero_are_one_scenario(fmus):
    camp = Campaign(base=Scenario(t_final=1.0), factors=[make_factor("x0.psi", [0.0, -0.0])], engine="inprocess")
    try:
        cases = expand(camp)
    except CampaignError as exc:         # refused as a repeated level: fine
        assert "same scenario" in str(exc) or "repeat" in str(exc), str(exc)
        return
    # was: two cases with two keys (json writes -0.0), i.e. one scenario run twice under two names
    assert len({c.key for c in cases}) == 1, [(c.factors, c.key) for c in cases]
