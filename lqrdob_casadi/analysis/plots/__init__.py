"""The figures (matplotlib, Agg): time responses (:mod:`.time`), the loop in frequency (:mod:`.loop`),
the jitter comparison (:mod:`.jitter`) and the robustness study (:mod:`.robust`)."""
