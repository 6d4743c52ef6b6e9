"""The search wing: design spaces, scenarios and the searchers that walk them (grid, Adam, Optuna)."""
