"""The scenarios that ship with desim (package ``desim_scenarios``): the eight designed
environments (designed/), the studies (studies/) and experiment two's generated environments
(generated/). `desim.shipped` finds them by name."""
