# Low-level command of the whole robot (topic lowcmd, DDS rt/lowcmd). Motor indices 0-28 in Unitree's order
# (left leg 0-5, right leg 6-11, waist 12-14, left arm 15-21, right arm 22-28); 29-34 unused on the G1.
uint8 mode_pr           # 0 = pitch/roll ankle mode
uint8 mode_machine      # echoed from LowState
MotorCmd[35] motor_cmd
uint32[4] reserve
uint32 crc              # CRC-32 over the first 250 32-bit words of the packed message
