<?xml version="1.0" encoding="UTF-8"?>
<!-- Station line_scara (see line_scara.toml): unload a part into the shared zone, wait, retreat. -->
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence name="shift">
      <MoveTo name="out of the way" pose="clear"/>
      <KeepRunningUntilFailure>
        <Sequence name="unload one part">
          <Fallback name="a part in the gripper">
            <PartHeld name="still holding one?"/>
            <Sequence name="take the next part">
              <WaitForDigitalInput name="part at the source" signal="in4"/>
              <Pick name="pick it" pose="source" approach_mm="50"/>
              <MoveTo name="back out" pose="clear"/>
            </Sequence>
          </Fallback>
          <WaitForDigitalInput name="unloading section empty" signal="in5" level="false"/>
          <InZone name="in the zone" zone="pick">
            <Sequence name="unload">
              <Place name="into the unloading section" pose="slot" approach_mm="50"/>
              <Sleep name="let it settle" msec="{dwell_ms}"/>
              <MoveTo name="retreat" pose="clear"/>
            </Sequence>
          </InZone>
        </Sequence>
      </KeepRunningUntilFailure>
    </Sequence>
  </BehaviorTree>
</root>
