"""The teaching versions shown inline in Chapter 2 agree with the library (docs/ARCHITECTURE.md rule).

The functions are read from the chapter source itself (not copied), so a change to the chapter's
code is tested as written: each is located by name among the code cells and compiled on its own.
"""

from __future__ import annotations

import ast
from pathlib import Path

import jupytext
import numpy as np
import pytest

from actlib import tabular as planning

CHAPTER = Path(__file__).resolve().parents[1] / "chapters" / "ch02_background.md"


def chapter_function(name: str):
    """Compile the top-level ``def name`` found in the chapter's code cells; return the function."""
    cells = [cell.source for cell in jupytext.read(CHAPTER, fmt="md:myst").cells if cell.cell_type == "code"]
    for source in cells:
        for node in ast.parse(source).body:
            if isinstance(node, ast.FunctionDef) and node.name == name:
                namespace = {"np": np}
                exec(compile(ast.Module([node], type_ignores=[]), str(CHAPTER), "exec"), namespace)
                return namespace[name]
    raise LookupError(f"{CHAPTER.name} defines no function {name!r}")


value_iteration_teaching = chapter_function("value_iteration_teaching")
bisimulation_teaching = chapter_function("bisimulation_teaching")
distractor_corridor = chapter_function("distractor_corridor")


def random_mdp(seed, S=7, A=3):
    rng = np.random.default_rng(seed)
    return rng.dirichlet(np.ones(S), size=(S, A)), rng.normal(size=(S, A))


def lumpable_mdp(seed, blocks=(0, 1, 1, 2, 0, 2, 2), A=2):
    """Ground MDP whose states copy the rewards and block-level dynamics of a random 3-state MDP;
    each state splits its mass inside a target block at random, so bisimulation must recover
    exactly `blocks`."""
    rng = np.random.default_rng(seed)
    blocks = np.asarray(blocks)
    P_bar, R_bar = random_mdp(seed + 100, S=blocks.max() + 1, A=A)
    S = len(blocks)
    P = np.zeros((S, A, S))
    for s in range(S):
        for a in range(A):
            for b in range(blocks.max() + 1):
                members = np.flatnonzero(blocks == b)
                P[s, a, members] = P_bar[blocks[s], a, b] * rng.dirichlet(np.ones(len(members)))
    return P, R_bar[blocks], blocks


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_value_iteration_teaching_matches_library(seed):
    P, R = random_mdp(seed)
    V, _, history = planning.value_iteration(P, R, 0.9, tol=1e-10)
    V_teach, deltas = value_iteration_teaching(P, R, 0.9, len(history))
    np.testing.assert_allclose(V_teach, V, atol=1e-12)
    np.testing.assert_allclose(deltas, history, atol=1e-12)


def test_value_iteration_teaching_matches_library_on_the_gridworld():
    world = planning.make_gridworld(("....G", ".#..X", "..#..", ".....", "S...."), slip=0.2)
    V, _, history = planning.value_iteration(world.P, world.R, 0.95, tol=1e-10)
    V_teach, _ = value_iteration_teaching(world.P, world.R, 0.95, len(history))
    np.testing.assert_allclose(V_teach, V, atol=1e-12)


@pytest.mark.parametrize("length", [1, 3, 4])
def test_bisimulation_teaching_matches_library_on_the_chapter_example(length):
    P, R = distractor_corridor(length)
    labels = planning.bisimulation_partition(P, R)
    np.testing.assert_array_equal(bisimulation_teaching(P, R), labels)
    assert labels.max() + 1 == length + 1  # one block per cell, plus the goal


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_bisimulation_teaching_matches_library_on_lumpable_mdps(seed):
    P, R, blocks = lumpable_mdp(seed)
    labels = planning.bisimulation_partition(P, R)
    np.testing.assert_array_equal(bisimulation_teaching(P, R), labels)
    # same partition as the construction (labels may be numbered differently)
    assert np.array_equal(labels[:, None] == labels[None, :], blocks[:, None] == blocks[None, :])


@pytest.mark.parametrize("seed", [0, 1])
def test_bisimulation_teaching_matches_library_without_merges(seed):
    P, R = random_mdp(seed)
    np.testing.assert_array_equal(bisimulation_teaching(P, R), np.arange(len(R)))
    np.testing.assert_array_equal(planning.bisimulation_partition(P, R), np.arange(len(R)))
