"""Training campaigns in budgeted calls (``slr-campaign``): benchmark, training with quick
velocity evaluations, final evaluations, and a summary after every call.

``plans`` holds the named plans, ``state`` the folder layout and what carries a campaign from
call to call, ``steps`` the work, ``run`` one call, ``summary`` what it has shown.
"""
