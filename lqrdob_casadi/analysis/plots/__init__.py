"""The figures (matplotlib, Agg): time responses (:mod:`.time`), the loop in frequency (:mod:`.loop`),
the jitter comparison (:mod:`.jitter`), the robustness study (:mod:`.robust`), the tip-tilt mirror
(:mod:`.tiptilt`), and a fit against its data (:mod:`.fit`, :mod:`.fit_coupled`). Every figure a
command writes is drawn here, so the model and design rooms never import matplotlib."""
