"""A problem: the numbers of one case and everything that checks, converts and stores them.

Its sections (:mod:`.sections`), the problem itself (:mod:`.problem`), the checks that need the
model (:mod:`.checks`), units (:mod:`.units`), the standard atmosphere (:mod:`.atmosphere`),
the dotted keys that name every input (:mod:`.keys`), problem files (:mod:`.files`) and
measured data files (:mod:`.measurements`).
"""
