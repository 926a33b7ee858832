"""The controller kinds (``docs/model.md`` §8.5) and the seed range, named once; light to import (configs
validate against them)."""

#: ``apid`` (the default, corrected a-PID), ``apid-study`` (the study's literal rule), ``pid``
#: (fixed gains), ``ip`` (inverse-Preisach open loop).
KINDS = ("apid", "apid-study", "pid", "ip")

#: The largest seed: seeds go to numpy's ``RandomState`` (sensor noise, initial angles), which
#: takes 0 … 2³² − 1.
MAX_SEED = 2**32 - 1
