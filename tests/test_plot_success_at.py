"""`dexplore-plot --at`: training curves read at given times, against hand-computed means."""

import gzip
import json

import pytest

from dexplore.cli import plot as plot_cli


def _rows(n=30, dt=2.0):
    # iteration i finishes at i * dt seconds; success i / 100, from frame 0 half that, length 10 + i
    return [{"iteration": i, "time_s": i * dt, "env_steps": 1000 * i, "success_rate": i / 100.0,
             "env/success_from_frame_0": i / 200.0, "mean_episode_length": 10.0 + i} for i in range(1, n + 1)]


def test_success_at_means_the_last_window_finished_by_each_time():
    rows = _rows()
    at = plot_cli.success_at(rows, [1.0, 2.0, 9.0, 40.0, 1e6], window=3)
    assert at[0] is None  # before the first iteration finished (t = 2 s)
    # by t = 2 s only iteration 1 has finished: the window holds one row
    assert at[1] == {"time_s": 2.0, "iteration": 1, "env_steps": 1000, "success": 0.01,
                     "from_frame_0": 0.005, "episode_length": 11.0}
    # by t = 9 s iterations 1-4 have finished; the last 3 are 2, 3, 4
    assert at[2]["iteration"] == 4 and at[2]["time_s"] == 8.0
    assert at[2]["success"] == pytest.approx(0.03) and at[2]["from_frame_0"] == pytest.approx(0.015)
    assert at[2]["episode_length"] == pytest.approx(13.0)
    # t = 40 s: iterations 18, 19, 20
    assert at[3]["iteration"] == 20 and at[3]["success"] == pytest.approx(0.19)
    # long after the run stopped (its last iteration ended at 60 s): no values, only the end
    assert at[4] == {"ended_at_s": 60.0}


def test_success_at_marks_times_after_the_run_stopped():
    rows = _rows(10)  # iterations end every 2 s, the last at 20 s; no iteration_time_s logged
    at = plot_cli.success_at(rows, [20.0, 21.5, 22.0, 22.5], window=2)
    # within one iteration's time of the end it is still the run's last value (a 420-s budget
    # ends a little before 420 s); later it is "ended"
    assert [a["iteration"] for a in at[:3]] == [10, 10, 10]
    assert at[3] == {"ended_at_s": 20.0}
    rows[-1]["iteration_time_s"] = 5.0  # a logged duration of the last iteration sets the grace
    assert plot_cli.success_at(rows, [24.0, 25.5], window=2)[0]["iteration"] == 10
    assert plot_cli.success_at(rows, [24.0, 25.5], window=2)[1] == {"ended_at_s": 20.0}
    table = plot_cli.format_success_at({"r": plot_cli.success_at(rows, [25.5])}, [25.5])
    assert "| r | 25.5 | run ended at 20 s | - | - | - | - |" in table


def test_success_at_leaves_out_what_a_run_did_not_log():
    rows = [{k: v for k, v in r.items() if k != "env/success_from_frame_0"} for r in _rows(5)]
    rows[-1]["success_rate"] = None  # a logged null is left out of the mean, not read as 0
    rows.insert(0, {"iteration": 0})  # no time_s: skipped
    at = plot_cli.success_at(rows, [10.0], window=2)[0]
    assert at["from_frame_0"] is None
    assert at["success"] == pytest.approx(0.04)  # iteration 4 alone: iteration 5's value is null
    with pytest.raises(ValueError, match="window must be at least 1"):
        plot_cli.success_at(rows, [1.0], window=0)


def test_plot_at_prints_the_table_and_writes_json(tmp_path, capsys):
    a, b = tmp_path / "run_a", tmp_path / "run_b"
    a.mkdir(), b.mkdir()
    (a / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in _rows(10)))
    # a results folder keeps its metrics gzipped, and a shorter run has no iteration yet at 1 s
    with gzip.open(b / "metrics.jsonl.gz", "wt") as f:
        f.writelines(json.dumps(r) + "\n" for r in _rows(4, dt=3.0))
    out = tmp_path / "plots"
    assert plot_cli.main([str(a), "--compare", str(b), "--out", str(out), "--at", "1", "6", "--window", "2"]) == 0
    printed = capsys.readouterr().out
    assert "| run_a | 6 | 2.5 % | 1.2 % | 12.5 | 3 | 0.0M |" in printed
    assert "| run_b | 1 | no iteration yet |" in printed
    saved = json.loads((out / "success_at.json").read_text())
    assert saved["times_s"] == [1.0, 6.0] and saved["window"] == 2
    assert saved["runs"]["run_b"][0] is None
    assert saved["runs"]["run_b"][1]["iteration"] == 2 and saved["runs"]["run_b"][1]["success"] == pytest.approx(0.015)
    assert (out / "success_vs_time.png").is_file()


def test_plot_at_refuses_bad_arguments_before_writing(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.jsonl").write_text(json.dumps(_rows(1)[0]) + "\n")
    for bad in (["--at", "-5"], ["--at", "10", "--window", "0"]):
        with pytest.raises(SystemExit) as e:  # argparse's usage error
            plot_cli.main([str(run), "--out", str(tmp_path / "p"), *bad])
        assert e.value.code == 2
        assert "dexplore-plot: error: --at wants times >= 0 and --window at least 1" in capsys.readouterr().err
    assert not (tmp_path / "p").exists()
