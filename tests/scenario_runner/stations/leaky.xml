<?xml version="1.0" encoding="UTF-8"?>
<!-- leaky.toml's tree: the starter's, with a Holding tree that drops the part. -->
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence name="shift">
      <MoveHome name="go to ready" joints="ready"/>
      <KeepRunningUntilFailure>
        <SubTree ID="Cycle" name="cycle"/>
      </KeepRunningUntilFailure>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="Cycle">
    <Sequence>
      <Fallback name="have a part">
        <PartHeld name="already holding one"/>
        <Sequence name="fetch one">
          <WaitForDigitalInput name="wait for a part" signal="digital_in0" level="true"/>
          <Pick name="pick the part" pose="pick" approach_mm="50"/>
        </Sequence>
      </Fallback>
      <Place name="put it down" pose="place" approach_mm="50"/>
      <MoveHome name="back to ready" joints="ready"/>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="StartTree">
    <SetDigitalOutput name="lamp on" signal="digital_out0" value="true"/>
  </BehaviorTree>

  <BehaviorTree ID="StopTree">
    <Sequence>
      <SetDigitalOutput name="lamp off" signal="digital_out0" value="false"/>
      <!-- A halted move brakes for a moment (the robot refuses a new move until it has stopped). -->
      <Sleep name="let the arm brake" msec="500"/>
      <MoveHome name="park the arm" joints="park"/>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="LetGo">
    <SetVacuum name="vacuum off" on="false"/>
  </BehaviorTree>

  <BehaviorTree ID="AbortTree">
    <SetDigitalOutput name="lamp off" signal="digital_out0" value="false"/>
  </BehaviorTree>
</root>
