"""From a problem to verified results: IPOPT on the transcription (:mod:`.ipopt`), one case
(:mod:`.single`), the independent re-integration every result must pass (:mod:`.verification`),
what a solve returns (:mod:`.solution`) and many cases at once (:mod:`.batch`)."""
