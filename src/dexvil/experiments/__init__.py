"""The paper's experiments and studies: their plan (budgets, run specs), `dexvil reproduce`, the robustness
study, the demo, the summary table and the figures."""
