"""The dream scores (src/diffusion/metrics.py) on frames whose answers are known."""

from __future__ import annotations

import math

import pytest
import torch

from src.diffusion.metrics import (
    MAX_PSNR_DB,
    dream_metrics,
    frame_psnr,
    mean_score,
    moving_mask,
    moving_psnr,
    nearest_dream,
    per_pair_scores,
    score,
    task_direction_score,
)

SIZE = 16


def _frames(value: float, count: int = 1) -> torch.Tensor:
    return torch.full((count, 1, SIZE, SIZE), value)


def test_psnr_of_a_known_error_and_of_an_exact_copy():
    true = _frames(0.5)
    # An error of 0.1 on every pixel: MSE 0.01, 20 dB; of 0.01: 40 dB.
    assert frame_psnr(true + 0.1, true).item() == pytest.approx(20.0, abs=1e-4)
    assert frame_psnr(true - 0.01, true).item() == pytest.approx(40.0, abs=1e-3)
    # One frame per score: the second frame's error does not leak into the first's.
    both = frame_psnr(torch.cat([true + 0.1, true]), torch.cat([true, true]))
    assert both.tolist() == pytest.approx([20.0, MAX_PSNR_DB], abs=1e-4)
    assert MAX_PSNR_DB == 100.0
    # uint8-like frames without a channel axis, in float64: every axis but the first.
    flat = torch.zeros(2, 4, 4, dtype=torch.float64)
    assert frame_psnr(flat + 0.1, flat).tolist() == pytest.approx([20.0, 20.0], abs=1e-9)


def test_scores_take_model_frames_in_minus_one_to_one():
    # 0.2 in [-1, 1] is 0.1 in [0, 1] intensity: 20 dB, MSE 0.01.
    current = _frames(-1.0, 2)
    future = _frames(0.0, 2)
    scores = per_pair_scores(future + 0.2, current, future, moving_threshold=0.1)
    assert scores["psnr"].tolist() == pytest.approx([20.0, 20.0], abs=1e-4)
    assert scores["mse"].tolist() == pytest.approx([0.01, 0.01], abs=1e-6)
    assert set(scores) == {"psnr", "psnr_moving", "ssim", "mse"}


def test_moving_region_is_the_pixels_that_change_by_more_than_the_threshold():
    current = torch.zeros(1, 1, 4, 4)
    future = current.clone()
    future[0, 0, 0, 0] = 0.3  # moves
    future[0, 0, 0, 1] = 0.1  # does not, at threshold 0.2
    mask = moving_mask(current, future, threshold=0.2)
    assert mask.sum().item() == 1 and mask[0, 0, 0, 0]
    assert moving_mask(current, future, threshold=0.05).sum().item() == 2


def test_moving_psnr_scores_only_the_moving_pixels():
    current = torch.zeros(1, 1, SIZE, SIZE)
    future = current.clone()
    future[..., :2, :2] = 1.0  # 4 moving pixels of 256
    moving = moving_mask(current, future, 0.1)
    wrong_where_moving = future.clone()
    wrong_where_moving[..., :2, :2] -= 0.1
    # Error 0.1 on the 4 moving pixels: 20 dB over them, 64× less MSE over the frame.
    assert moving_psnr(wrong_where_moving, future, moving).item() == pytest.approx(20.0, abs=1e-4)
    assert frame_psnr(wrong_where_moving, future).item() == pytest.approx(
        20.0 + 10 * math.log10(64), abs=1e-4
    )
    # An error where nothing moves costs the frame, not the moving region.
    wrong_elsewhere = future.clone()
    wrong_elsewhere[..., 8:, 8:] += 0.1
    assert moving_psnr(wrong_elsewhere, future, moving).item() == pytest.approx(MAX_PSNR_DB)
    assert frame_psnr(wrong_elsewhere, future).item() < 30.0


def test_a_pair_without_motion_has_no_moving_score_and_the_mean_leaves_it_out():
    current = _frames(0.0, 2)
    future = current.clone()
    future[0, :, :4, :4] = 0.5  # the first pair moves, the second does not
    imagined = future.clone()
    imagined[0, :, :4, :4] = 0.4  # off by 0.05 in intensity on the moving pixels
    scores = per_pair_scores(imagined, current, future, moving_threshold=0.1)
    assert not math.isnan(scores["psnr_moving"][0].item())
    assert math.isnan(scores["psnr_moving"][1].item())
    assert mean_score(scores["psnr_moving"]) == pytest.approx(scores["psnr_moving"][0].item())
    assert math.isnan(mean_score(torch.tensor([math.nan])))
    averaged = score(imagined, current, future, moving_threshold=0.1)
    assert averaged["psnr"] == pytest.approx(scores["psnr"].mean().item())
    assert averaged["psnr_moving"] == pytest.approx(scores["psnr_moving"][0].item())


def test_nearest_dream_is_the_one_closest_to_the_truth():
    truth = _frames(0.2)
    dreams = torch.cat([_frames(0.9), _frames(0.25), _frames(-0.5)])
    assert nearest_dream(dreams, truth) == 1
    assert nearest_dream(dreams.flip(0), truth) == 1
    assert nearest_dream(torch.cat([_frames(-0.5), truth]), truth) == 1


def test_task_direction_score_counts_hits_and_chance():
    scored = task_direction_score([True, True, False, True], [2, 3, 2, 4])
    assert scored["task_direction"] == 0.75
    assert scored["task_direction_states"] == 4
    assert scored["task_direction_chance"] == pytest.approx((1 / 2 + 1 / 3 + 1 / 2 + 1 / 4) / 4)
    assert task_direction_score([], []) == {
        "task_direction": None,
        "task_direction_states": 0,
        "task_direction_chance": None,
    }
    with pytest.raises(ValueError, match="2 hits for 1 states"):
        task_direction_score([True, False], [2])


class _Dreamer:
    """A predictor that dreams the true future toward ``toward(state)`` and a blank
    frame toward every other task."""

    def __init__(self, futures, toward):
        self.futures, self.toward = futures, toward
        self.task_vocabulary = ["kettle", "microwave", "light switch"]

    def predict(self, frame, generator, tasks):
        state = int(frame.flatten()[0].item())
        if tasks[0] == self.toward(state):
            return self.futures[state : state + 1]
        return torch.full_like(frame, -1.0)


@pytest.mark.parametrize("right_way", [True, False])
def test_bench_sampler_task_direction_scores_dreams_toward_the_task_in_progress(right_way):
    from src.bench.sampler import HeldOutPairs, task_direction

    states = 4
    # State i: frame filled with i (to be recognised), a future that is not blank.
    current = torch.arange(states, dtype=torch.float32).view(-1, 1, 1, 1).expand(-1, 1, 8, 8)
    future = torch.rand(states, 1, 8, 8, generator=torch.Generator().manual_seed(0)) * 0.5
    tasks = ["kettle", "microwave", "kettle", "light switch"]
    remaining = [["kettle", "microwave"], ["microwave", "light switch", "kettle"]]
    remaining += [["kettle", "light switch"], ["light switch", "kettle"]]
    held_out = HeldOutPairs(current.clone(), future, tasks, remaining)

    def toward(state):
        left = remaining[state]
        return tasks[state] if right_way else next(t for t in left if t != tasks[state])

    scored = task_direction(_Dreamer(future, toward), held_out, count=8, seed=0)
    assert scored["task_direction"] == (1.0 if right_way else 0.0)
    assert scored["task_direction_states"] == states
    assert scored["task_direction_chance"] == pytest.approx((1 / 2 + 1 / 3 + 1 / 2 + 1 / 2) / 4)


def test_the_modules_psnr_is_per_frame_then_averaged():
    metrics = dream_metrics()
    true = _frames(0.5, 2)
    pred = true.clone()
    pred[0] += 0.1  # 20 dB
    pred[1] += 0.01  # 40 dB
    metrics.update(pred[:1], true[:1])
    metrics.update(pred[1:], true[1:])
    computed = metrics.compute()
    # The mean of the frames' PSNR, 30 dB; the PSNR of the pooled MSE would be 23 dB.
    assert computed["psnr"].item() == pytest.approx(30.0, abs=1e-3)
    assert computed["mse"].item() == pytest.approx((0.01 + 0.0001) / 2, rel=1e-4)
