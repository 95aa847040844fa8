"""The paper's three experiments end to end: scenarios as data (:mod:`.scenario`), the
recorded run as arrays (:mod:`.run_data`, read from MCAP by :mod:`.mcap_input`),
pass/fail criteria (:mod:`.criteria`), figures (:mod:`.figures`), summaries
(:mod:`.summary`) and the orchestration of the real nodes (:mod:`.runner`)."""
