"""A recorded run turned into pictures and a summary (``report BAG --out DIR``)."""
