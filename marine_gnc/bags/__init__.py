"""rosbag2 bags: a split-capable, crash-safe writer, a checked reader, recovery (no ROS here).

- :mod:`~marine_gnc.bags.format`: what the parts share: storage ids, the version-9
  ``metadata.yaml`` Jazzy's rosbag2 writes, :class:`BagError`, the Jazzy typestore, message
  stamps and CDR padding of serialized bytes, QoS profiles.
- :mod:`~marine_gnc.bags.writer`: :class:`BagWriter`, serialized CDR in, an MCAP (or sqlite3)
  bag out, split by size or duration, chunks on disk within ``flush_interval``.
- :mod:`~marine_gnc.bags.reader`: :func:`check_bag` and :class:`BagReader` (rosbags).
- :mod:`~marine_gnc.bags.recovery`: :func:`recover_bag` (the ``bag_recover`` command), a new
  bag from every whole chunk of a damaged or unfinished one.

Errors are :class:`BagError` and name the file: an output path that exists, a directory
without ``metadata.yaml``, a truncated or corrupt storage file, an unknown storage id.
A message that does not deserialize is skipped and counted (``BagReader.corrupt``).
"""

from marine_gnc.bags.format import (BagError, CHUNK_SIZE, check_bag_metadata,
                                    CUSTOM_DATA_RECORD, header_stamp_ns, jazzy_typestore,
                                    METADATA, metadata_info, NAMESPACE_KEY, qos_profile_dict,
                                    STORAGES, TopicInfo, VERSION, write_metadata,
                                    zero_cdr_padding)
from marine_gnc.bags.reader import BagReader, check_bag
from marine_gnc.bags.recovery import FileRecovery, recover_bag, recovered_path, Recovery
from marine_gnc.bags.writer import BagWriteError, BagWriter, RESERVE

__all__ = [
    'BagError', 'BagReader', 'BagWriteError', 'BagWriter', 'CHUNK_SIZE', 'check_bag',
    'check_bag_metadata', 'CUSTOM_DATA_RECORD', 'FileRecovery', 'header_stamp_ns',
    'jazzy_typestore', 'METADATA', 'metadata_info', 'NAMESPACE_KEY', 'qos_profile_dict',
    'recover_bag', 'recovered_path', 'Recovery', 'RESERVE', 'STORAGES', 'TopicInfo', 'VERSION',
    'write_metadata', 'zero_cdr_padding',
]
