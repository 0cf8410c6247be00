"""Numbers published in the thesis, for display next to ours. Never used as results.

Transcribed exactly as printed (printed precision kept) from the table named in each dictionary's
docstring.  Chapter 3's entries are ``(mean, 95% CI half-width)`` over the thesis's 5 seeds;
Chapter 4's pairs are ``(IQM, IQR)`` (Table 4.1), ``(mean, std)`` over 5 seeds (Table 4.2) and
``(mean, population std)`` over 4 seeds (Table 4.3), as each docstring says.  Metric keys follow
:func:`actlib.metrics.factorization_scores`: ``diag`` (d̄), ``off_mean`` (ō), ``off_max``
(o_max); Chapter 3 uses its own off-diagonal score ``off_ch3``.
"""

from __future__ import annotations

#: Table 3.2 (Factorization metrics): method -> domain -> metric -> (mean, CI).
TABLE_3_2: dict[str, dict[str, dict[str, tuple[float, float]]]] = {
    "acf": {
        "grid2d": {"diag": (0.996, 0.000), "off_ch3": (0.000, 0.000), "off_max": (0.000, 0.000)},
        "fourrooms": {"diag": (0.792, 0.090), "off_ch3": (0.003, 0.002), "off_max": (0.014, 0.013)},
        "taxi": {"diag": (0.635, 0.091), "off_ch3": (0.024, 0.009), "off_max": (0.348, 0.136)},
        "doorkey": {"diag": (0.494, 0.042), "off_ch3": (0.032, 0.007), "off_max": (0.709, 0.149)},
    },
    "gcl": {
        "grid2d": {"diag": (0.982, 0.024), "off_ch3": (0.001, 0.002), "off_max": (0.002, 0.003)},
        "fourrooms": {"diag": (0.151, 0.093), "off_ch3": (0.016, 0.012), "off_max": (0.083, 0.057)},
        "taxi": {"diag": (0.532, 0.061), "off_ch3": (0.038, 0.009), "off_max": (0.526, 0.082)},
        "doorkey": {"diag": (0.402, 0.057), "off_ch3": (0.037, 0.014), "off_max": (0.457, 0.077)},
    },
    "dms": {
        "grid2d": {"diag": (0.632, 0.096), "off_ch3": (0.049, 0.056), "off_max": (0.072, 0.087)},
        "fourrooms": {"diag": (0.000, 0.000), "off_ch3": (0.000, 0.000), "off_max": (0.000, 0.000)},
        "taxi": {"diag": (0.215, 0.046), "off_ch3": (0.019, 0.007), "off_max": (0.221, 0.068)},
        "doorkey": {"diag": (0.220, 0.027), "off_ch3": (0.039, 0.009), "off_max": (0.517, 0.096)},
    },
    "markov": {
        "grid2d": {"diag": (0.521, 0.016), "off_ch3": (0.464, 0.016), "off_max": (0.874, 0.026)},
        "fourrooms": {"diag": (0.081, 0.119), "off_ch3": (0.013, 0.019), "off_max": (0.061, 0.092)},
        "taxi": {"diag": (0.281, 0.062), "off_ch3": (0.016, 0.007), "off_max": (0.313, 0.140)},
        "doorkey": {"diag": (0.128, 0.103), "off_ch3": (0.015, 0.016), "off_max": (0.310, 0.302)},
    },
}

#: Table 3.1 (Modularity M and compactness C): method -> domain -> metric -> (mean, CI).
TABLE_3_1: dict[str, dict[str, dict[str, tuple[float, float]]]] = {
    "acf": {"doorkey": {"modularity": (0.47, 0.04), "compactness": (0.48, 0.08)},
            "fourrooms": {"modularity": (0.62, 0.05), "compactness": (0.64, 0.06)},
            "grid2d": {"modularity": (1.00, 0.00), "compactness": (1.00, 0.00)},
            "taxi": {"modularity": (0.62, 0.05), "compactness": (0.49, 0.08)}},
    "dms": {"doorkey": {"modularity": (0.25, 0.05), "compactness": (0.27, 0.03)},
            "fourrooms": {"modularity": (0.28, 0.07), "compactness": (0.68, 0.08)},
            "grid2d": {"modularity": (0.19, 0.08), "compactness": (0.20, 0.06)},
            "taxi": {"modularity": (0.31, 0.04), "compactness": (0.24, 0.04)}},
    "gcl": {"doorkey": {"modularity": (0.27, 0.08), "compactness": (0.29, 0.07)},
            "fourrooms": {"modularity": (0.20, 0.05), "compactness": (0.24, 0.12)},
            "grid2d": {"modularity": (0.99, 0.01), "compactness": (0.91, 0.16)},
            "taxi": {"modularity": (0.56, 0.08), "compactness": (0.43, 0.06)}},
    "markov": {"doorkey": {"modularity": (0.16, 0.05), "compactness": (0.22, 0.06)},
               "fourrooms": {"modularity": (0.12, 0.04), "compactness": (0.33, 0.06)},
               "grid2d": {"modularity": (0.30, 0.14), "compactness": (0.73, 0.12)},
               "taxi": {"modularity": (0.38, 0.03), "compactness": (0.33, 0.02)}},
}

#: Table 3.3 (Ablation on Minigrid-DoorKey, 5 seeds): ablation -> metric -> (mean, 95% CI).
#: Keys follow :data:`actlib.experiments.factorization.ACF_ABLATIONS`, plus ``"full"`` for ACF.
TABLE_3_3: dict[str, dict[str, tuple[float, float]]] = {
    "full": {"diag": (0.5650, 0.0423), "off_max": (0.2499, 0.0213)},
    "factored_markov": {"diag": (0.4861, 0.0491), "off_max": (0.2635, 0.0339)},
    "no_forward": {"diag": (0.1987, 0.0588), "off_max": (0.1028, 0.0340)},
    "no_inverse": {"diag": (0.5294, 0.0274), "off_max": (0.1918, 0.0280)},
    "no_policy": {"diag": (0.4630, 0.0694), "off_max": (0.2301, 0.0543)},
    "no_ratio": {"diag": (0.5083, 0.0767), "off_max": (0.2353, 0.0352)},
}

#: Table 4.1 (Aggregate results, nonlinear dynamics + nonlinear mixing): method -> metric ->
#: (IQM, IQR) across the five toy DBN domains.  The baseline rows (gcl ... acf) are the IQM and
#: IQR (:func:`actlib.metrics.iqm_iqr`) of Table 4.2's five domain means; the Nash-ACF and
#: weighted-sum rows are not reproducible from Table 4.2 (see ``tests/test_thesis_numbers.py``).
TABLE_4_1: dict[str, dict[str, tuple[float, float]]] = {
    "gcl": {"diag": (0.799, 0.121), "off_mean": (0.086, 0.018), "off_max": (0.348, 0.145)},
    "vae": {"diag": (0.586, 0.110), "off_mean": (0.125, 0.058), "off_max": (0.438, 0.104)},
    "markov": {"diag": (0.672, 0.077), "off_mean": (0.122, 0.025), "off_max": (0.440, 0.080)},
    "dms": {"diag": (0.558, 0.039), "off_mean": (0.110, 0.034), "off_max": (0.527, 0.134)},
    "acf": {"diag": (0.840, 0.067), "off_mean": (0.036, 0.016), "off_max": (0.175, 0.068)},
    "nash_at": {"diag": (0.917, 0.121), "off_mean": (0.009, 0.036), "off_max": (0.045, 0.174)},
    "nash_a": {"diag": (0.894, 0.159), "off_mean": (0.009, 0.032), "off_max": (0.047, 0.151)},
    "nash_t": {"diag": (0.662, 0.193), "off_mean": (0.040, 0.054), "off_max": (0.236, 0.325)},
    "ws_at": {"diag": (0.842, 0.367), "off_mean": (0.014, 0.036), "off_max": (0.063, 0.161)},
    "ws_a": {"diag": (0.843, 0.417), "off_mean": (0.013, 0.031), "off_max": (0.063, 0.166)},
    "ws_t": {"diag": (0.606, 0.223), "off_mean": (0.063, 0.072), "off_max": (0.233, 0.288)},
}

#: Table 4.2 (Per-domain results, nonlinear dynamics + nonlinear mixing; best configuration per
#: method and domain): method -> domain -> metric -> (mean, std) over 5 seeds.  Baselines are
#: printed to 3 decimals, the Nash-ACF (``nash_*``) and weighted-sum (``ws_*``) rows to 2.
TABLE_4_2: dict[str, dict[str, dict[str, tuple[float, float]]]] = {
    "gcl": {
        "dbn_diagonal": {"diag": (0.855, 0.156), "off_mean": (0.101, 0.095), "off_max": (0.269, 0.160)},
        "dbn_lower_triangular": {"diag": (0.894, 0.039), "off_mean": (0.051, 0.008), "off_max": (0.255, 0.020)},
        "dbn_coupled_actions": {"diag": (0.734, 0.065), "off_mean": (0.096, 0.016), "off_max": (0.551, 0.093)},
        "dbn_dense_dag": {"diag": (0.809, 0.180), "off_mean": (0.078, 0.070), "off_max": (0.359, 0.330)},
        "dbn_two_cycle": {"diag": (0.704, 0.208), "off_mean": (0.084, 0.007), "off_max": (0.415, 0.057)},
    },
    "vae": {
        "dbn_diagonal": {"diag": (0.795, 0.156), "off_mean": (0.065, 0.058), "off_max": (0.177, 0.128)},
        "dbn_lower_triangular": {"diag": (0.648, 0.181), "off_mean": (0.159, 0.115), "off_max": (0.394, 0.260)},
        "dbn_coupled_actions": {"diag": (0.572, 0.100), "off_mean": (0.193, 0.103), "off_max": (0.498, 0.076)},
        "dbn_dense_dag": {"diag": (0.538, 0.055), "off_mean": (0.101, 0.027), "off_max": (0.507, 0.087)},
        "dbn_two_cycle": {"diag": (0.441, 0.167), "off_mean": (0.115, 0.114), "off_max": (0.421, 0.277)},
    },
    "markov": {
        "dbn_diagonal": {"diag": (0.813, 0.047), "off_mean": (0.116, 0.043), "off_max": (0.335, 0.169)},
        "dbn_lower_triangular": {"diag": (0.713, 0.105), "off_mean": (0.113, 0.055), "off_max": (0.399, 0.154)},
        "dbn_coupled_actions": {"diag": (0.636, 0.233), "off_mean": (0.232, 0.027), "off_max": (0.723, 0.098)},
        "dbn_dense_dag": {"diag": (0.666, 0.138), "off_mean": (0.108, 0.048), "off_max": (0.442, 0.127)},
        "dbn_two_cycle": {"diag": (0.616, 0.121), "off_mean": (0.138, 0.074), "off_max": (0.480, 0.255)},
    },
    "dms": {
        "dbn_diagonal": {"diag": (0.892, 0.079), "off_mean": (0.052, 0.041), "off_max": (0.192, 0.102)},
        "dbn_lower_triangular": {"diag": (0.538, 0.317), "off_mean": (0.128, 0.036), "off_max": (0.614, 0.188)},
        "dbn_coupled_actions": {"diag": (0.577, 0.202), "off_mean": (0.120, 0.037), "off_max": (0.564, 0.066)},
        "dbn_dense_dag": {"diag": (0.558, 0.341), "off_mean": (0.087, 0.046), "off_max": (0.441, 0.267)},
        "dbn_two_cycle": {"diag": (0.422, 0.248), "off_mean": (0.121, 0.030), "off_max": (0.576, 0.112)},
    },
    "acf": {
        "dbn_diagonal": {"diag": (0.929, 0.043), "off_mean": (0.045, 0.019), "off_max": (0.097, 0.050)},
        "dbn_lower_triangular": {"diag": (0.883, 0.095), "off_mean": (0.025, 0.015), "off_max": (0.145, 0.096)},
        "dbn_coupled_actions": {"diag": (0.815, 0.120), "off_mean": (0.054, 0.070), "off_max": (0.215, 0.241)},
        "dbn_dense_dag": {"diag": (0.821, 0.143), "off_mean": (0.036, 0.055), "off_max": (0.213, 0.328)},
        "dbn_two_cycle": {"diag": (0.758, 0.263), "off_mean": (0.028, 0.035), "off_max": (0.168, 0.209)},
    },
    "nash_at": {
        "dbn_diagonal": {"diag": (0.98, 0.00), "off_mean": (0.02, 0.01), "off_max": (0.07, 0.03)},
        "dbn_lower_triangular": {"diag": (0.95, 0.01), "off_mean": (0.00, 0.00), "off_max": (0.01, 0.02)},
        "dbn_coupled_actions": {"diag": (0.61, 0.09), "off_mean": (0.07, 0.03), "off_max": (0.42, 0.18)},
        "dbn_dense_dag": {"diag": (0.94, 0.02), "off_mean": (0.00, 0.00), "off_max": (0.00, 0.00)},
        "dbn_two_cycle": {"diag": (0.80, 0.12), "off_mean": (0.03, 0.01), "off_max": (0.15, 0.09)},
    },
    "nash_a": {
        "dbn_diagonal": {"diag": (0.97, 0.00), "off_mean": (0.04, 0.01), "off_max": (0.15, 0.05)},
        "dbn_lower_triangular": {"diag": (0.93, 0.03), "off_mean": (0.01, 0.01), "off_max": (0.05, 0.06)},
        "dbn_coupled_actions": {"diag": (0.55, 0.03), "off_mean": (0.04, 0.03), "off_max": (0.23, 0.20)},
        "dbn_dense_dag": {"diag": (0.92, 0.02), "off_mean": (0.01, 0.01), "off_max": (0.03, 0.05)},
        "dbn_two_cycle": {"diag": (0.81, 0.05), "off_mean": (0.01, 0.01), "off_max": (0.05, 0.04)},
    },
    "nash_t": {
        "dbn_diagonal": {"diag": (0.99, 0.00), "off_mean": (0.00, 0.00), "off_max": (0.02, 0.02)},
        "dbn_lower_triangular": {"diag": (0.71, 0.12), "off_mean": (0.04, 0.02), "off_max": (0.23, 0.13)},
        "dbn_coupled_actions": {"diag": (0.60, 0.09), "off_mean": (0.04, 0.04), "off_max": (0.25, 0.24)},
        "dbn_dense_dag": {"diag": (0.62, 0.12), "off_mean": (0.05, 0.02), "off_max": (0.30, 0.11)},
        "dbn_two_cycle": {"diag": (0.61, 0.02), "off_mean": (0.08, 0.02), "off_max": (0.49, 0.12)},
    },
    "ws_at": {
        "dbn_diagonal": {"diag": (0.95, 0.02), "off_mean": (0.03, 0.03), "off_max": (0.09, 0.06)},
        "dbn_lower_triangular": {"diag": (0.81, 0.24), "off_mean": (0.01, 0.02), "off_max": (0.07, 0.09)},
        "dbn_coupled_actions": {"diag": (0.42, 0.10), "off_mean": (0.09, 0.04), "off_max": (0.44, 0.19)},
        "dbn_dense_dag": {"diag": (0.90, 0.03), "off_mean": (0.01, 0.01), "off_max": (0.03, 0.06)},
        "dbn_two_cycle": {"diag": (0.66, 0.24), "off_mean": (0.01, 0.01), "off_max": (0.03, 0.03)},
    },
    "ws_a": {
        "dbn_diagonal": {"diag": (0.96, 0.00), "off_mean": (0.03, 0.02), "off_max": (0.11, 0.07)},
        "dbn_lower_triangular": {"diag": (0.92, 0.03), "off_mean": (0.01, 0.01), "off_max": (0.05, 0.06)},
        "dbn_coupled_actions": {"diag": (0.50, 0.19), "off_mean": (0.06, 0.02), "off_max": (0.33, 0.12)},
        "dbn_dense_dag": {"diag": (0.91, 0.03), "off_mean": (0.00, 0.01), "off_max": (0.02, 0.04)},
        "dbn_two_cycle": {"diag": (0.53, 0.18), "off_mean": (0.01, 0.01), "off_max": (0.03, 0.04)},
    },
    "ws_t": {
        "dbn_diagonal": {"diag": (0.81, 0.07), "off_mean": (0.10, 0.04), "off_max": (0.27, 0.11)},
        "dbn_lower_triangular": {"diag": (0.58, 0.08), "off_mean": (0.06, 0.04), "off_max": (0.29, 0.21)},
        "dbn_coupled_actions": {"diag": (0.55, 0.10), "off_mean": (0.02, 0.04), "off_max": (0.08, 0.15)},
        "dbn_dense_dag": {"diag": (0.52, 0.08), "off_mean": (0.06, 0.03), "off_max": (0.27, 0.16)},
        "dbn_two_cycle": {"diag": (0.60, 0.33), "off_mean": (0.07, 0.04), "off_max": (0.28, 0.18)},
    },
}

#: Table 4.3 (Nash-ACF on Taxi and DoorKey): latent count K of each domain.
TABLE_4_3_K: dict[str, int] = {"taxi": 6, "doorkey": 7}

#: Table 4.3 (Nash-ACF on Taxi and DoorKey): domain -> seed -> phase -> metric -> value, phase
#: ``"before"`` (ACF encoder) or ``"after"`` (Nash-ACF adapter); the printed cd, co, co_max
#: columns are ``diag``, ``off_mean``, ``off_max``.
TABLE_4_3_PER_SEED: dict[str, dict[int, dict[str, dict[str, float]]]] = {
    "taxi": {
        106: {"before": {"diag": 0.719, "off_mean": 0.022, "off_max": 0.445},
              "after": {"diag": 0.697, "off_mean": 0.015, "off_max": 0.180}},
        107: {"before": {"diag": 0.552, "off_mean": 0.040, "off_max": 0.395},
              "after": {"diag": 0.636, "off_mean": 0.021, "off_max": 0.181}},
        108: {"before": {"diag": 0.500, "off_mean": 0.014, "off_max": 0.302},
              "after": {"diag": 0.508, "off_mean": 0.004, "off_max": 0.068}},
        110: {"before": {"diag": 0.675, "off_mean": 0.053, "off_max": 0.519},
              "after": {"diag": 0.633, "off_mean": 0.025, "off_max": 0.234}},
    },
    "doorkey": {
        142: {"before": {"diag": 0.450, "off_mean": 0.011, "off_max": 0.175},
              "after": {"diag": 0.485, "off_mean": 0.008, "off_max": 0.121}},
        143: {"before": {"diag": 0.490, "off_mean": 0.027, "off_max": 0.606},
              "after": {"diag": 0.485, "off_mean": 0.013, "off_max": 0.196}},
        144: {"before": {"diag": 0.572, "off_mean": 0.017, "off_max": 0.255},
              "after": {"diag": 0.556, "off_mean": 0.006, "off_max": 0.081}},
        145: {"before": {"diag": 0.393, "off_mean": 0.035, "off_max": 0.562},
              "after": {"diag": 0.388, "off_mean": 0.018, "off_max": 0.356}},
    },
}

#: Table 4.3 (Nash-ACF on Taxi and DoorKey), "Mean" rows: domain -> phase -> metric ->
#: (mean, std) over the 4 seeds of :data:`TABLE_4_3_PER_SEED`; the std is the population std
#: (``ddof=0``), which reproduces all 12 printed stds (the sample std only 1 of 12).
TABLE_4_3_MEAN: dict[str, dict[str, dict[str, tuple[float, float]]]] = {
    "taxi": {"before": {"diag": (0.611, 0.089), "off_mean": (0.032, 0.015), "off_max": (0.415, 0.079)},
             "after": {"diag": (0.619, 0.069), "off_mean": (0.016, 0.008), "off_max": (0.166, 0.061)}},
    "doorkey": {"before": {"diag": (0.476, 0.065), "off_mean": (0.022, 0.009), "off_max": (0.399, 0.187)},
                "after": {"diag": (0.479, 0.060), "off_mean": (0.011, 0.005), "off_max": (0.188, 0.105)}},
}
