"""Lesson 09 (the CPU-speed appendix): its timings are positive medians, the bf16 verdict is worded from lesson
08's results as the seeds allow, and the benchmark summaries read the committed files."""

from __future__ import annotations

import pytest
import torch

from seeklib.lessons import cpu_speed as cs

torch.set_num_threads(1)


def test_timings_are_positive_and_bf16_rounds_a_product_by_about_its_precision():
    matmul = cs.matmul_timing(repeats=2, n=32)
    assert matmul["fp32_ms"] > 0 and matmul["bf16_ms"] > 0
    assert 1e-4 < matmul["bf16_rel_error"] < 2e-2  # 8 significant bits: ~2^-9 per operand
    adam = cs.adam_timing(repeats=2, hidden=16)
    assert set(adam) == {"for-loop", "foreach", "fused"} and min(adam.values()) > 0


@pytest.mark.timeout(300)
def test_a_stack_of_seeds_is_timed_against_the_same_seeds_alone():
    t = cs.stack_timing(k=2, repeats=1)
    assert t["alone"] > 0 and t["stacked"] > 0


def test_the_bf16_verdict_says_an_ordering_where_three_seeds_against_three_all_order():
    metrics = {"bf16_final_per_seed": [362.0, 867.0, 344.0], "fp32_final_per_seed_at_bf16_steps": [2710.0, 1240.0,
               1348.0], "bf16_within_fp32_spread": False, "bf16_compared_at_step": 300_000, "bf16_native": True,
               "bf16_rank_test": {"u": 0.0, "pairs": 9, "p_value": 0.1}}  # fmt: skip
    text = cs.bf16_verdict_text(metrics)
    assert "outside the fp32 seeds' spread" in text and "an ordering of the seeds" in text and "300,000" in text
    assert cs.bf16_verdict_text({}).startswith("Not measured")


def test_the_d3qn_precision_text_reads_lesson_07s_record_and_says_when_it_is_partial_or_missing():
    record = {"verdict": "d3qn_bf16 (5 seeds) at 400,000 steps: not shown apart.", "complete": False,
              "score": "mean of the last 3 evaluations, 0.001 exploration",
              "per_seed": {"d3qn": {"final": {"0": 10.71, "1": 9.0}},
                           "d3qn_bf16": {"final": {"0": 12.57}}}}  # fmt: skip
    text = cs.d3qn_precision_text({"precision": record})
    assert text.startswith(record["verdict"]) and "d3qn: 10.7, 9.0; d3qn_bf16: 12.6" in text
    assert "mean of the last 3 evaluations" in text and "partial comparison" in text
    assert "partial" not in cs.d3qn_precision_text({"precision": {**record, "complete": True}})
    assert cs.d3qn_precision_text({}).startswith("Not measured yet")


def test_benchmark_summaries_read_the_committed_files():
    assert cs.bench_summary("bench_td3.txt", lines=3).count("\n") == 2
    assert "no bench_none.txt" in cs.bench_summary("bench_none.txt")


@pytest.mark.parametrize("stem", ["08_td3_mujoco", "09_cpu_speed"])
def test_lessons_08_and_09_keep_every_code_cell_short_and_open_and_close_as_asked(stem):
    """Issue 40: every code cell <= 25 lines; goals and runtimes first, a recap and exercises with solutions last."""
    import nbformat

    nb = nbformat.read(cs.REPO / "notebooks" / f"{stem}.ipynb", as_version=4)
    long = {i: n for i, c in enumerate(nb.cells)
            if c.cell_type == "code" and (n := len(c.source.strip().splitlines())) > 25}  # fmt: skip
    assert long == {}, f"{stem}: code cells longer than 25 lines (cell: lines): {long}"
    text = "\n".join(c.source for c in nb.cells if c.cell_type == "markdown")
    for words in ("What you will be able to do", "**Runtime**", "| `tutorial` (default) |", "## Recap", "## Exercises",
                  "<details><summary>Solution</summary>", "https://arxiv.org/abs/"):  # fmt: skip
        assert words in text, (stem, words)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), f"{stem}: commit it stripped"
