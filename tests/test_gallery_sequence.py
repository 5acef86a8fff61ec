"""``dreams --sequence``: dreams along the scripted expert's episode through several
tasks, each column conditioned on the task in progress there."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

TASKS = ["microwave", "kettle"]


@pytest.fixture(scope="module")
def conditioned_tiny_model(tmp_path_factory):
    """An untrained 32 px task-conditioned export (k = 5, the lite preset), 1 DDIM step."""
    import torch
    from conftest import TINY_NET

    from src.diffusion.predictor import SubgoalPredictor
    from src.diffusion.sampling import make_training_scheduler
    from src.diffusion.unet import ConditionalUNet

    torch.manual_seed(0)
    net = ConditionalUNet(**TINY_NET, task_vocabulary=TASKS)
    data = {"k": 5, "image_size": 32, "render_preset": "lite"}
    model = SubgoalPredictor(
        net, dict(make_training_scheduler().config), "cpu", steps=1, data_config=data
    )
    return model.save_weights(tmp_path_factory.mktemp("model") / "conditioned.safetensors")


def test_sequence_gallery_columns_follow_the_experts_completions(
    conditioned_tiny_model, tmp_path, capsys
):
    import imageio.v3 as iio

    from src.cli import main
    from src.diffusion.gallery import SEQUENCE_DPI, SEQUENCE_ROWS, sequence_figure_inches
    from src.kitchen.env import make_franka_kitchen
    from src.kitchen.expert import KitchenExpert, run_episode

    out = tmp_path / "sequence.png"
    columns = 5
    argv = ["dreams", "--checkpoint", str(conditioned_tiny_model), "--out", str(out)]
    argv += ["--sequence", *TASKS, "--columns", str(columns), "--seed", "0"]
    assert main([*argv, "--max_steps", "400"]) == 0
    printed = capsys.readouterr().out.splitlines()

    # One panel per row (I_t, dream, I_{t+k}, chained) and column, at the figure's size.
    width, height = sequence_figure_inches(columns, len(SEQUENCE_ROWS))
    image = iio.imread(out)
    assert image.shape[:2] == (round(height * SEQUENCE_DPI), round(width * SEQUENCE_DPI))

    # The same expert episode, played alone, completes the tasks at the same steps...
    env = make_franka_kitchen(TASKS, 400)
    completions = run_episode(env, KitchenExpert(env, TASKS), 0, order=TASKS).completions
    env.close()
    assert set(completions) == set(TASKS)
    assert str(completions) in printed[0]
    # ...and each column's task is the first one not completed at its step t.
    table = {
        cells[0]: cells[1:]
        for line in printed
        if line.startswith("| ") and not line.startswith("| task")
        for cells in [[cell.strip() for cell in line.strip("|").split("|")]]
    }
    assert list(table) == TASKS
    steps = {task: [int(t) for t in table[task][1].split()] for task in TASKS}
    assert sum(int(table[task][0]) for task in TASKS) == columns
    assert all(steps[task] for task in TASKS)  # both tasks' stretches are shown
    assert all(t < completions["microwave"] for t in steps["microwave"])
    assert all(completions["microwave"] <= t < completions["kettle"] for t in steps["kettle"])
    assert steps["microwave"][0] == 0 and all(t % 5 == 0 for t in sum(steps.values(), []))
    for task in TASKS:  # PSNR (dB) of the dream, of copy-current, their gap, the chain's
        dream, copy, gap, chained = (float(value) for value in table[task][2:])
        assert dream > 0 and copy > 0 and chained > 0
        assert gap == pytest.approx(dream - copy, abs=0.02)  # as printed
    assert printed[-1] == f"dreams → {out}"


def test_sequence_scores_are_each_tasks_mean_psnr_of_dream_copy_and_chain():
    import numpy as np

    from src.diffusion.gallery import SequenceGallery, sequence_scores

    futures = np.full((3, 8, 8), 100, dtype=np.uint8)
    current = futures.copy()
    current[:, :4] = 151  # copying I_t is off by 51 grey levels (0.2) on half the frame
    dreams = futures.copy()
    dreams[0] += 51  # off by 0.2 everywhere: 10 log10(1 / 0.04)
    dreams[1] += 51
    # dreams[2] is exact: the 100 dB cap
    gallery = SequenceGallery(
        times=[0, 5, 10], tasks=["microwave", "microwave", None], current=current,
        dreams=dreams, futures=futures, chained=futures.copy(),
    )  # fmt: skip
    rows = {row["task"]: row for row in sequence_scores(gallery, TASKS)}
    assert set(rows) == {"microwave", "kettle", "(all done)"}
    off_everywhere, off_on_half = 10 * np.log10(1 / 0.04), 10 * np.log10(1 / 0.02)
    microwave = rows["microwave"]
    assert (microwave["columns"], microwave["steps"]) == (2, "0 5")
    assert microwave["dream_psnr"] == pytest.approx(off_everywhere, abs=1e-4)
    assert microwave["copy_psnr"] == pytest.approx(off_on_half, abs=1e-4)
    assert microwave["dream_minus_copy"] == pytest.approx(off_everywhere - off_on_half, abs=1e-4)
    assert microwave["chained_psnr"] == pytest.approx(100.0)
    assert rows["(all done)"]["dream_psnr"] == pytest.approx(100.0)
    assert rows["kettle"]["columns"] == 0 and np.isnan(rows["kettle"]["dream_psnr"])
