"""crosscheck: the same scenes rendered by Mitsuba 3, compared per technique."""
