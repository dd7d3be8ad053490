"""IK solvers. Each is ``solve_<name>(problem: IKProblem, **options) -> SolverOutput``."""
