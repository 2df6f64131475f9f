"""The thesis: its published values, its conditions as builders of problems, its reproduction.

The package's face holds only the published values (:mod:`bikeopt.thesis.published`), which
import nothing from bikeopt, so every layer may use them (the data generator draws its riders
around them). The builders of the thesis's problems are in :mod:`bikeopt.thesis.conditions` and
the reproduction report in :mod:`bikeopt.thesis.reproduction` and :mod:`bikeopt.thesis.report`;
they sit above the estimation layer.
"""

from bikeopt.thesis.published import (
    LATERAL_GAINS,
    MODEL_CONDITIONS,
    STEERING_GAINS,
    TABLE_3_1,
    TABLE_3_2,
    TABLE_3_3,
    TABLE_3_4,
    TABLE_3_5,
    TABLE_3_6,
    TABLE_4_1,
    TABLE_D_1,
    lateral_gains,
    table_4_1,
)

__all__ = ["LATERAL_GAINS", "MODEL_CONDITIONS", "STEERING_GAINS", "TABLE_3_1", "TABLE_3_2",
           "TABLE_3_3", "TABLE_3_4", "TABLE_3_5", "TABLE_3_6", "TABLE_4_1", "TABLE_D_1",
           "lateral_gains", "table_4_1"]
