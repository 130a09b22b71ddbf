"""Hill-climbing policy search over gaits: a short approximate Q-learning phase, then the greedy policy's loop is
perturbed (shift it, lengthen or shorten a stroke, swap or insert moves; several at once at a local optimum),
each candidate is run on the task for whole loops, and kept if it earned more. Every decision spent evaluating
is a decision of the agent, so its cost compares with any learner's.
"""

from __future__ import annotations

import dataclasses
from functools import partial
from typing import Any, ClassVar

import numpy as np

from learners.approx import Approx, ApproxSettings
from learners.cycles import (
    Edit,
    apply_edit,
    coarse_edits,
    cycle_key,
    doubling_steps,
    fine_edits,
    inverse_actions,
    longest_line,
    policy_loops,
    random_fine_edit,
    reach_policy,
)
from learners.feature_agent import check_move_model
from learners.settings import COUNT, POSITIVE_COUNT, check_int, setting
from learners.tables import MAX_TABLE_VALUE

# The score of a candidate whose window never completed (it could not be reached or followed).
FAILED = -MAX_TABLE_VALUE


@dataclasses.dataclass(frozen=True)
class SearchSettings(ApproxSettings):
    """The hyperparameters of `Search`: approx's, for the learning phase, then the search's own."""

    learn_decisions: int = setting(
        1000,
        COUNT,
        "decisions of approximate Q-learning before the search, >= 0.",
        "Default 1000: on the crawler approx has a forward gait well below the optimum by then, which leaves the "
        "search a gap.",
    )
    warmup_loops: int = setting(
        1,
        COUNT,
        "unscored loops of a candidate once reached, >= 0.",
        "Default 1: the robot's body settles into a new gait within a loop (the oracle's screening warms up one loop "
        "too).",
    )
    evaluation_decisions: int = setting(
        1,
        POSITIVE_COUNT,
        "scored decisions per window at least, in whole loops (one at least), >= 1.",
        "Default 1: one loop, since a crawler gait repeats its loop's reward once settled.",
    )
    fine_edits: int = setting(
        10,
        COUNT,
        "pair edits (insert or remove a move and its opposite) tried per best cycle, at random after its shape "
        "changes, >= 0.",
        "Default 10, as the crawler oracle's local search.",
    )
    kick_edits: int = setting(
        8,
        partial(check_int, low=2),
        "most random changes made at once by a kick, >= 2.",
        "Default 8: on 17 x 25 buckets kicks of 2-3 changes left 3 of 5 tuning seeds at 53-54 % of the optimum after "
        "10,000 decisions, where 2-8 changes took them to 69-97 %.",
    )


class Search(Approx):
    """Approximate Q-learning for ``learn_decisions``, then hill climbing on its greedy gait by executed reward.

    The search's parameters are the gait itself: one cycle of moves, a few dozen numbers. A cycle lives in the
    move graph the agent knows: a pair's next state once tried, before that ``move_model``'s prediction from
    the task (an (n_states, n_actions) int array, -1 for none), illegal moves left out. The lecture's
    algorithm runs on it:

    - start: the loops of approx's greedy policy in the graph (it settles into one of them from any state),
      each scored, the best kept;
    - perturb: one edit of the best cycle (``learners.cycles``): shift it along any move, lengthen or shorten
      a stroke (a run of moves and its opposite run), each by 1, 2, 4 ... moves up to an eighth of the longest
      line in the graph, or swap two moves; then ``fine_edits`` random insertions or removals of a pair of
      opposite moves. The shape changes come first, in random order. An edit that is no cycle in the graph,
      or a cycle already scored, costs nothing. Once all of them are scored the best is a local optimum, and
      each later candidate is a kick: 2 to ``kick_edits`` random shape changes at once, with steps up to a
      quarter of the longest line (a valley one change wide is crossed in one candidate);
    - evaluate by running: the agent walks the graph's shortest path to the candidate, runs ``warmup_loops``
      unscored loops (the body settles into the gait) and scores the mean reward of the fewest whole loops
      that cover ``evaluation_decisions``. A window that cuts a loop would mismeasure the gait by up to a
      loop's swing. A move that leaves the cycle restarts the warm-up; a window not done within
      ``n_states + 2 * (warm-up + scored decisions)`` decisions fails;
    - keep if better: a candidate that scored more than the best becomes the best, and the search goes on
      from its edits. If no kick finds a new cycle, the best is run and re-scored (its mean is kept).

    Greedy actions run the best cycle, and reach it from any other state by the shortest path in the graph
    (approx's greedy action where it cannot be reached); before the search has a best they are approx's. A
    task without a move model works too: the graph is then the moves tried.

    Hyperparameters: `SearchSettings`.
    """

    # Cycles remembered with their scores, so that a neighbour met again is not run again (a ring).
    TRIED_CAPACITY: ClassVar[int] = 1024
    # Draws of a kick at most before the best is run again instead; a draw that is no new cycle costs nothing.
    KICK_ATTEMPTS: ClassVar[int] = 100
    name: ClassVar[str] = "search"
    uses_move_model: ClassVar[bool] = True
    _array_names: ClassVar[tuple[str, ...]] = (
        *Approx._array_names,
        "predicted_next_states",
        "next_states",
        "inverse_actions",
        "best_states",
        "best_policy",
        "candidate_states",
        "candidate_policy",
        "tried_keys",
        "tried_scores",
        "search_scores",
    )
    _scalar_names: ClassVar[tuple[str, ...]] = (
        *Approx._scalar_names,
        "best_length",
        "best_scorings",
        "candidate_length",
        "streak",
        "scored",
        "window_decisions",
        "windows",
        "tried_count",
        "queue_seed",
        "queue_position",
        "improved_at",
        "move_surprises",
        "longest_line",
    )
    settings_class: ClassVar[type[SearchSettings]] = SearchSettings
    settings: SearchSettings

    def _build(self, features: np.ndarray | None, move_model: np.ndarray | None) -> None:
        self._predicted_next_states = check_move_model(move_model, self.n_states, self.n_actions)
        super()._build(features, move_model)
        shape = (self.n_states, self.n_actions)
        self._next_states = np.full(shape, -1, dtype=np.int64)  # seen, the latest per pair
        self._inverse_actions = np.full(self.n_actions, self.n_actions, dtype=np.int64)  # n_actions: none
        self._best_states = np.full(self.n_states, -1, dtype=np.int64)
        self._best_policy = np.zeros(self.n_states, dtype=np.int64)
        self._candidate_states = np.full(self.n_states, -1, dtype=np.int64)
        self._candidate_policy = np.zeros(self.n_states, dtype=np.int64)
        self._tried_keys = np.zeros(self.TRIED_CAPACITY, dtype=np.int64)
        self._tried_scores = np.zeros(self.TRIED_CAPACITY, dtype=np.float64)
        self._search_scores = np.zeros(2)  # [the best's mean score, reward summed in the current window]
        self.best_length = self.best_scorings = self.candidate_length = 0
        self.streak = self.scored = self.window_decisions = self.windows = 0
        self.tried_count = self.queue_seed = self.queue_position = self.improved_at = self.move_surprises = 0
        self.longest_line = 0

    def _after_load(self) -> None:
        super()._after_load()
        # Derived from the checkpointed state, rebuilt when what they depend on changes: the graph (a new move
        # seen or a mask changed bumps its version), the routes to a cycle, approx's greedy loops, the edits.
        self._graph_version = 0
        self._known_graph: tuple[int, np.ndarray] | None = None
        self._routes: dict[str, tuple[Any, np.ndarray]] = {}
        self._loops: tuple[Any, list[tuple[list[int], tuple[int, ...]]]] | None = None
        self._edit_list: tuple[tuple[int, int], list[Edit]] | None = None

    # ----- the graph and the cycles in it -------------------------------------------------------
    @property
    def searching(self) -> bool:
        return self.decisions >= self.settings.learn_decisions

    def _graph(self) -> np.ndarray:
        """Next state of every move the agent knows (seen, else predicted), -1 where unknown or illegal."""
        if self._known_graph is None or self._known_graph[0] != self._graph_version:
            known = np.where(self._next_states >= 0, self._next_states, self._predicted_next_states)
            self._known_graph = self._graph_version, np.where(self._legal_masks != 0, known, -1)
        return self._known_graph[1]

    def _record_mask(self, state: int, legal: np.ndarray) -> None:
        if not np.array_equal(self._legal_masks[state] != 0, legal):
            self._graph_version += 1
        super()._record_mask(state, legal)

    def _cycle(self, which: str) -> tuple[list[int], tuple[int, ...]]:
        length = getattr(self, which + "_length")
        states = getattr(self, f"_{which}_states")[:length]
        return [int(s) for s in states], tuple(int(a) for a in getattr(self, f"_{which}_policy")[:length])

    def _set_cycle(self, which: str, states: list[int], actions: tuple[int, ...]) -> None:
        getattr(self, f"_{which}_states")[:] = -1
        getattr(self, f"_{which}_policy")[:] = 0
        getattr(self, f"_{which}_states")[: len(states)] = states
        getattr(self, f"_{which}_policy")[: len(states)] = actions
        setattr(self, which + "_length", len(states))

    def _route(self, which: str) -> np.ndarray:
        """The reach-then-run policy of the best or the candidate cycle on the current graph (-1: unreachable)."""
        states, actions = self._cycle(which)
        cached = self._routes.get(which)
        if cached is None or cached[0] != (self._graph_version, states, actions):
            cached = (self._graph_version, states, actions), reach_policy(self._graph(), states, actions)
            self._routes[which] = cached
        return cached[1]

    def _approx_greedy(self) -> np.ndarray:
        q = self._features @ self._weights
        return np.argmax(np.where(self._legal_masks != 0, q, -np.inf), axis=1)

    def greedy_loops(self) -> list[tuple[list[int], tuple[int, ...]]]:
        """Every loop of approx's greedy policy in the graph (a policy settles into one of them from any state),
        canonical, in order of their lowest state."""
        cached = self._loops
        if cached is not None and cached[0][0] == self._graph_version and np.array_equal(cached[0][1], self._weights):
            return cached[1]
        loops = policy_loops(self._graph(), self._approx_greedy())
        self._loops = (self._graph_version, self._weights.copy()), loops
        return loops

    def _untried(self, cycles: list[tuple[list[int], tuple[int, ...]]]) -> tuple[list[int], tuple[int, ...]] | None:
        filled = self._tried_keys[: min(self.tried_count, self.TRIED_CAPACITY)]
        return next((cycle for cycle in cycles if not (filled == cycle_key(*cycle)).any()), None)

    def _start_search(self) -> None:
        """The first loop of approx's greedy policy not yet scored becomes the first candidate (the others follow
        it); none if every one failed, until approx's policy changes."""
        start = self._untried(self.greedy_loops())
        if start is not None:
            self._inverse_actions = inverse_actions(self._graph())
            self.longest_line = longest_line(self._graph())
            self._set_cycle("candidate", *start)

    # ----- acting and learning -----------------------------------------------------------------
    def _choose(self, state: int, legal: np.ndarray) -> int:
        if not self.searching:
            return super()._choose(state, legal)
        if self.candidate_length == 0:
            self._start_search()
            if self.candidate_length == 0:  # no cycle yet: approx goes on learning
                return super()._choose(state, legal)
        action = int(self._route("candidate")[state])
        if action < 0 or not legal[action]:
            return self._argmax(self._values(state), legal)
        return action

    def _greedy_table(self) -> np.ndarray:
        if self.best_length == 0:
            return super()._greedy_table()
        route = self._route("best")
        table = super()._greedy_table().copy()
        reachable = np.flatnonzero(route >= 0)
        table[reachable] = 0.0
        table[reachable, route[reachable]] = 1.0
        return table

    def _learn(
        self, state: int, action: int, reward: float, next_state: int, next_legal: np.ndarray | None, terminated: bool
    ) -> None:
        if not terminated and self._next_states[state, action] != next_state:
            seen = self._next_states[state, action]
            self.move_surprises += int(seen >= 0)
            known = seen if seen >= 0 else self._predicted_next_states[state, action]
            self._graph_version += int(known != next_state)  # a predicted move confirmed changes nothing
            self._next_states[state, action] = next_state
        if not self.searching or self.candidate_length == 0:
            super()._learn(state, action, reward, next_state, next_legal, terminated)
            return
        self._counts[state, action] += 1
        self.window_decisions += 1
        states, actions = self._cycle("candidate")
        length = len(states)
        index = states.index(state) if state in states else -1
        if not terminated and index >= 0 and actions[index] == action and states[(index + 1) % length] == next_state:
            self.streak += 1
            if self.streak > self.settings.warmup_loops * length:
                self._search_scores[1] += reward
                self.scored += 1
        else:  # off the cycle: the warm-up starts again once it is back on
            self.streak = self.scored = 0
            self._search_scores[1] = 0.0
        target = length * max(1, -(-self.settings.evaluation_decisions // length))
        if self.scored == target:
            self._end_window(float(self._search_scores[1]) / target)
        elif self.window_decisions >= self.n_states + 2 * (self.settings.warmup_loops * length + target):
            self._end_window(FAILED)

    # ----- the hill climb ----------------------------------------------------------------------
    def _end_window(self, score: float) -> None:
        states, actions = self._cycle("candidate")
        key = cycle_key(states, actions)
        self._remember(key, score)
        best_key = cycle_key(*self._cycle("best")) if self.best_length else None
        if key == best_key and score > FAILED:  # the best re-scored: keep the mean of its scores
            total = self._search_scores[0] * self.best_scorings + score
            self.best_scorings += 1
            self._search_scores[0] = total / self.best_scorings
        elif score > FAILED and (self.best_length == 0 or score > self._search_scores[0]):
            self._set_cycle("best", states, actions)
            self._search_scores[0], self.best_scorings = score, 1
            self.improved_at = self.decisions + 1  # this decision's update completes the window
            self.queue_seed, self.queue_position = int(self.rng.integers(2**62)), 0
        self.windows += 1
        self.streak = self.scored = self.window_decisions = 0
        self._search_scores[1] = 0.0
        if self.best_length == 0:  # the start failed: approx learns on, and the search starts again later
            self.candidate_length = 0
            return
        self._set_cycle("candidate", *self._next_candidate())

    def _remember(self, key: int, score: float) -> None:
        filled = min(self.tried_count, self.TRIED_CAPACITY)
        found = np.flatnonzero(self._tried_keys[:filled] == key)
        slot = int(found[0]) if found.size else self.tried_count % self.TRIED_CAPACITY
        self._tried_keys[slot], self._tried_scores[slot] = key, score
        self.tried_count += 0 if found.size else 1

    def _edits(self) -> list[Edit]:
        """The best cycle's edits in the order tried: shape changes shuffled, then pair edits shuffled."""
        best_key = cycle_key(*self._cycle("best"))
        if self._edit_list is None or self._edit_list[0] != (best_key, self.queue_seed):
            _, actions = self._cycle("best")
            order = np.random.default_rng(self.queue_seed)
            coarse = list(dict.fromkeys(coarse_edits(actions, self._inverse_actions, self._steps())))
            fine = [e for e in dict.fromkeys(fine_edits(actions, self._inverse_actions)) if e not in set(coarse)]
            chosen = order.permutation(len(fine))[: self.settings.fine_edits]
            edits = [coarse[i] for i in order.permutation(len(coarse))] + [fine[i] for i in chosen]
            self._edit_list = ((best_key, self.queue_seed), edits)
        return self._edit_list[1]

    def _steps(self, kick: bool = False) -> tuple[int, ...]:
        """Shape changes of 1, 2, 4, ... moves, up to an eighth of the longest line in the graph (a quarter in a
        kick): on a fine grid a gait must change by several moves to change its speed much, and one move at a
        time would spend the budget (the rule of the crawler oracle's local search)."""
        return doubling_steps(self.longest_line // (4 if kick else 8))

    def _next_candidate(self) -> tuple[list[int], tuple[int, ...]]:
        """The next edit of the best that is a cycle in the graph and was never scored; the best itself once
        there is none left."""
        rival = self._untried(self.greedy_loops())  # the start's rivals first
        if rival is not None:
            return rival
        graph, edits = self._graph(), self._edits()
        best_start = self._cycle("best")[0][0]
        while self.queue_position < len(edits):
            self.queue_position += 1
            edited = apply_edit(graph, best_start, edits[self.queue_position - 1])
            if edited is not None and self._untried([edited]) is not None:
                return edited
        return self._kick(graph)

    def _kick(self, graph: np.ndarray) -> tuple[list[int], tuple[int, ...]]:
        """A few random shape changes of the best at once: every single one is scored, so a better gait needs
        a larger step (on the 17 x 25 crawler, from the arm-sweep gait to a hand stroke, shifted and grown
        together). The best itself if KICK_ATTEMPTS draws find no new cycle."""
        best = self._cycle("best")
        for _ in range(self.KICK_ATTEMPTS):
            states, actions = best
            for _ in range(int(self.rng.integers(2, self.settings.kick_edits + 1))):
                edit: Edit | None
                if self.rng.random() < 0.5:
                    edits = list(dict.fromkeys(coarse_edits(actions, self._inverse_actions, self._steps(kick=True))))
                    edit = edits[int(self.rng.integers(len(edits)))]
                else:
                    edit = random_fine_edit(actions, self._inverse_actions, self.rng)
                edited = None if edit is None else apply_edit(graph, states[0], edit)
                if edited is None:
                    break
                states, actions = edited
            else:
                if self._untried([(states, actions)]) is not None:
                    return states, actions
        return best

    def exploration_level(self) -> float:
        """The learning phase's mean bonus, then the best cycle's score (mean reward per decision)."""
        if self.best_length == 0:
            return super().exploration_level()
        return float(self._search_scores[0])
