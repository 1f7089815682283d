<?xml version="1.0" encoding="UTF-8"?>
<!-- The daemon's process test station (see cycle.toml). -->
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence name="shift">
      <MoveHome name="go to ready" joints="ready"/>
      <KeepRunningUntilFailure>
        <SubTree ID="Cycle" name="cycle" _autoremap="true"/>
      </KeepRunningUntilFailure>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="Cycle">
    <Sequence>
      <WaitForDigitalInput name="wait for a part" signal="digital_in0" level="true"/>
      <DaemonTestBegin name="new record" part_type="block" part_id="{part_id}"/>
      <Pick name="pick the part" pose="pick" approach_mm="30"/>
      <DaemonTestStep name="picked" part_id="{part_id}" step="picked" location="gripper"/>
      <Place name="put it down" pose="place" approach_mm="30"/>
      <DaemonTestFinish name="done" part_id="{part_id}" verdict="accept" destination="place"/>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="StartTree">
    <Sequence>
      <SetDigitalOutput name="lamp on" signal="digital_out0" value="true"/>
      <SetDigitalOutput name="hot air on" signal="tool_out1" value="true"/>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="StopTree">
    <Sequence>
      <SetDigitalOutput name="lamp off" signal="digital_out0" value="false"/>
      <!-- A halted move brakes for a moment (the robot refuses a new move until it has stopped). -->
      <Sleep name="let the arm brake" msec="500"/>
      <MoveHome name="park the arm" joints="park"/>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="AbortTree">
    <Sequence>
      <SetDigitalOutput name="hot air off" signal="tool_out1" value="false"/>
      <SetDigitalOutput name="lamp off" signal="digital_out0" value="false"/>
    </Sequence>
  </BehaviorTree>
</root>
