"""What is made from a results folder: the leaderboard (markdown, CSV, JSON), its HTML page and
figures, and the comparison of a new pair against a baseline; `columns` holds the metric columns
and their formatting that every report shares.

Imports the grid, the formats and the data below it, never the CLI."""
