"""``spinsail validate``: every stage of every event of a campaign, as records run by the
campaign runner (``validate``), and the function each kind of stage calls (``steps``)."""
