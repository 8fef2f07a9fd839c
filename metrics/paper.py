"""The STELLA paper's scores (section 4.1): outlier rule, MedAE_xy, MedAE_u, t_covered, N_tracks/N_GT.

Made exact: errors are taken over the one-to-one pairs of the evaluation grid (see `evaluate`),
medians are numpy medians (mean of the two middle values for an even count), percentiles use
numpy's default linear rule, and skewness is Pearson's median skewness 3 (mean - median) / std
with the population std (NaN when std is 0 or there are no pairs).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

__all__ = ["error_summary", "outlier_track_ids"]


def outlier_track_ids(pred: pd.DataFrame, factor: float | None) -> np.ndarray:
    """Ids of predicted tracks whose maximum speed exceeds ``factor`` x the median sample speed.

    The median is taken over all predicted samples of the sequence, |u| = hypot(u, v) in px/s.
    ``factor=None`` disables the rule.
    """
    if factor is None or len(pred) == 0:
        return np.empty(0, np.int64)
    speed = np.hypot(pred["u"].to_numpy(np.float64), pred["v"].to_numpy(np.float64))
    limit = factor * np.median(speed)
    max_speed = pd.Series(speed).groupby(pred["track_id"].to_numpy()).max()
    return max_speed.index[max_speed.to_numpy() > limit].to_numpy(np.int64)


def error_summary(errors: np.ndarray, prefix: str) -> dict[str, float]:
    """Median, 25th and 75th percentiles and median skewness of per-pair errors.

    Keys ``medae_<prefix>``, ``medae_<prefix>_p25``, ``medae_<prefix>_p75``, ``skew_<prefix>``;
    all NaN for no pairs.
    """
    errors = np.asarray(errors, np.float64)
    if len(errors) == 0:
        nan = float("nan")
        return {
            f"medae_{prefix}": nan,
            f"medae_{prefix}_p25": nan,
            f"medae_{prefix}_p75": nan,
            f"skew_{prefix}": nan,
        }
    p25, median, p75 = np.percentile(errors, [25, 50, 75])
    std = errors.std()
    skew = 3.0 * (errors.mean() - median) / std if std > 0 else float("nan")
    return {
        f"medae_{prefix}": float(median),
        f"medae_{prefix}_p25": float(p25),
        f"medae_{prefix}_p75": float(p75),
        f"skew_{prefix}": float(skew),
    }
