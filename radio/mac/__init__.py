"""Medium access (DESIGN §4.4): the `Mac` protocol and the built-in rules, CSMA (the default),
slotted ALOHA and TDMA, each registered in the entry-point group ``desim.mac``."""

from radio.mac.aloha import SlottedAloha, aloha_from
from radio.mac.backoff import BackoffSlots
from radio.mac.base import Contention, Intent, Mac, contend_now
from radio.mac.csma import Csma, csma_from
from radio.mac.tdma import Tdma, tdma_from

__all__ = ["BackoffSlots", "Contention", "Csma", "Intent", "Mac", "SlottedAloha", "Tdma",
           "aloha_from", "contend_now", "csma_from", "tdma_from"]
