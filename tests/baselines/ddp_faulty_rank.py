"""`python -m pomdiffuser.train`, except that rank 1 dies (FAULT=die) or stalls (FAULT=stall) at its second step."""

import os
import sys
import time

from pomdiffuser.training import loop

if os.environ.get("RANK") == "1":
    real_step = loop._gradient_step
    calls = []

    def faulty_step(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            if os.environ["FAULT"] == "die":
                os._exit(13)
            time.sleep(600)
        return real_step(*args, **kwargs)

    loop._gradient_step = faulty_step

from pomdiffuser.train import main

sys.exit(main())
