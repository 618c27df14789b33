"""The figures (matplotlib, Agg): time responses (:mod:`.time`), the loop in frequency (:mod:`.loop`),
the jitter comparison (:mod:`.jitter`), the robustness study (:mod:`.robust`) and the tip-tilt mirror
(:mod:`.tiptilt`)."""
