"""EDS sections the tests add to the shipped fake-drive dictionary."""

#: Guard time 0x100C and life time factor 0x100D (CiA 301 node guarding), as a drive without
#: a consumer heartbeat has them.
GUARDING_OBJECTS = """
[100C]
ParameterName=Guard time
ObjectType=0x7
DataType=0x0006
AccessType=rw
DefaultValue=0
PDOMapping=0

[100D]
ParameterName=Life time factor
ObjectType=0x7
DataType=0x0005
AccessType=rw
DefaultValue=0
PDOMapping=0
"""
