"""The controller kinds (``docs/model.md`` §8.5), named once; light to import (configs validate against it)."""

#: ``apid`` (the default, corrected a-PID), ``apid-study`` (the study's literal rule), ``pid``
#: (fixed gains), ``ip`` (inverse-Preisach open loop).
KINDS = ("apid", "apid-study", "pid", "ip")
