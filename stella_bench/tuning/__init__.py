"""Tuning: Optuna studies of a detector x tracker pair's declared ranges on the val split
(`study.tune`), their objectives (`objectives`) and the tuned configurations they write
(`params_file`). A floor above `reports` (it pools metrics as the leaderboard does) and below `cli`."""
