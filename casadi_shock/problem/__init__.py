"""A problem: the numbers of one case and what checks, converts and stores them."""
