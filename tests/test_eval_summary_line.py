"""The per-split line dexplore-eval prints: a teacher's --repeats say how far the palm was moved,
a student's --latent-samples say they are prior samples (no palm is moved)."""

from __future__ import annotations

from dexplore.eval.run_report import split_summary_line

ONE = {"success_rate": 50.0, "sequences": 4, "T_err_all": 1.234, "R_err_all": 0.1234, "E_finger_all": 2.5,
       "vision_success_rate": 25.0, "contact_ratio": 60.0}
SEVERAL = {**ONE, "repeats": 3, "rollouts": 12, "perturb_m": 0.002, "success_rate_sem": 4.56,
           "fingertip_spread_cm": 0.789}


def test_single_rollout():
    assert split_summary_line("test", ONE) == (
        "dexplore-eval: test: success 50.0% over 4 sequences, T_err 1.23 cm, R_err 0.123 rad, E_finger 2.50 cm; "
        "vision success 25.0%, contact ratio 60.0%")


def test_repeats_name_the_palm_offset():
    assert split_summary_line("train", SEVERAL) == (
        "dexplore-eval: train: success 50.0% (+- 4.6 standard error over 3 rollouts each, palm moved up to 2 mm) "
        "over 4 sequences, T_err 1.23 cm, R_err 0.123 rad, E_finger 2.50 cm; vision success 25.0%, "
        "contact ratio 60.0%; fingertip spread over repeats 0.79 cm")


def test_latent_samples_name_the_prior_samples():
    line = split_summary_line("train", {**SEVERAL, "perturb_m": 0.0}, latent_samples=True)
    assert line == (
        "dexplore-eval: train: success 50.0% (+- 4.6 standard error over 3 prior samples per sequence) "
        "over 4 sequences, T_err 1.23 cm, R_err 0.123 rad, E_finger 2.50 cm; vision success 25.0%, "
        "contact ratio 60.0%; fingertip spread over prior samples 0.79 cm")
