"""One scenario of the paper, top to bottom: a random map, A*, and what each explorer labels.

python examples/gridworld/explore_one_scenario.py
"""

import numpy as np

import learnheur
from learnheur.explore import BackwardDijkstra, BackwardPHS, OptimalPath
from learnheur.heuristics import BoundedHeuristic, FunctionHeuristic

# The paper's grid world: 30x30, 33 % obstacles, 4-connected, Manhattan h_adm.
grid = learnheur.make("GridWorld-v0")
problem = grid.sample_problem(np.random.default_rng(7))

# A* with the admissible heuristic: an optimal path.
result = learnheur.astar(grid, problem)
print(f"A*: cost {result.cost}, {result.expanded} expansions, {len(result.path)} path nodes")

# Your own map works the same way: True = blocked, states are (row, col).
occupancy = np.zeros((5, 7), dtype=bool)
occupancy[1:4, 3] = True
mine = grid.problem(occupancy, start=(2, 0), goal=(2, 6))
print("own map:", learnheur.astar(grid, mine).path)

# What each explorer turns the scenario into (cost-to-go labels, exact or upper bound).
for explorer in (OptimalPath(), BackwardPHS(k_expl=4.25), BackwardDijkstra()):
    samples = explorer.explore(grid, problem)
    print(f"{explorer!r:50} {len(samples):4d} samples, {int(samples.exact.sum()):4d} exact")

# Any estimate becomes eps-admissible once clipped to [h_adm, eps * h_adm]: cost <= eps * optimal.
greedy = FunctionHeuristic(lambda s: 100.0, name="wild guess")
bounded = learnheur.astar(grid, problem, heuristic=BoundedHeuristic(greedy, eps=2.0))
print(f"bounded (eps=2): cost {bounded.cost} <= {2 * result.cost}, {bounded.expanded} expansions")

# Render the labelled region of PHS as text: '#' blocked, '.' unexplored, digits = cost-to-go mod 10.
labels = np.full(problem.context["occupancy"].shape, ".", dtype="<U1")
labels[problem.context["occupancy"]] = "#"
for s in BackwardPHS(k_expl=4.25).explore(grid, problem):
    labels[s.state] = str(int(s.cost_to_go) % 10)
labels[problem.start], labels[problem.goal] = "S", "G"
print("\n".join("".join(row) for row in labels))
