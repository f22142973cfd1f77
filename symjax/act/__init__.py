"""Acting on symbols: the trained agent, the task tests, plan execution with drift replanning."""
