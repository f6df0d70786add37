"""Controllers: fuzzy task-space control, backstepping platform control, task/null-space laws."""
