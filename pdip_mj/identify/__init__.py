"""Identification (placeholder)."""
from pdip_mj.identify.excitation import Excitation, Excited, parse_excitation
from pdip_mj.identify.logs import LOG_COLUMNS, Log, log_from_arrays, read_log
from pdip_mj.identify.fit import identify
