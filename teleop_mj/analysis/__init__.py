"""Analysis of the loop (layer ``analysis``): hybrid matrices, transmitted impedance and stability
(:mod:`~teleop_mj.analysis.hybrid`), the hybrid matrices identified from simulation
(:mod:`~teleop_mj.analysis.hybrid_identification`), the seed's behaviour (:mod:`~teleop_mj.analysis.seed_behaviour`).
"""
