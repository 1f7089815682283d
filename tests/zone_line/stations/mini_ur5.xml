<?xml version="1.0" encoding="UTF-8"?>
<!-- The test UR5: fetch a part from the shared zone (the reactive guard `pause` halts the visit), hand
     it to the AMR. Stopping: out of the zone, give it back, no part placed. -->
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence name="shift">
      <SetDigitalOutput name="no part placed" signal="digital_out1" value="false"/>
      <KeepRunningUntilFailure>
        <Sequence name="cycle">
          <Fallback name="a part in hand">
            <PartHeld name="holding one?"/>
            <Sequence name="fetch">
              <WaitForDigitalInput name="part in the slot" signal="digital_in1"/>
              <ReactiveSequence name="unless paused">
                <ScriptCondition name="not paused" code="!pause"/>
                <InZone name="in the zone" zone="pick">
                  <Sequence name="visit">
                    <Pick name="pick" pose="slot" approach_mm="30"/>
                    <MoveTo name="out" pose="clear"/>
                  </Sequence>
                </InZone>
              </ReactiveSequence>
            </Sequence>
          </Fallback>
          <WaitForDigitalInput name="AMR ready" signal="digital_in2"/>
          <Place name="onto the AMR" pose="amr_deck" approach_mm="30"/>
          <SetDigitalOutput name="placed" signal="digital_out1" value="true"/>
          <WaitForDigitalInput name="AMR took it" signal="digital_in2" level="false"/>
          <SetDigitalOutput name="placed off" signal="digital_out1" value="false"/>
        </Sequence>
      </KeepRunningUntilFailure>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="Stopping">
    <Sequence name="stopping">
      <!-- A Place halted after "vacuum off" leaves the part falling: let it land before the arm moves. -->
      <Sleep name="let the gripper settle" msec="150"/>
      <MoveTo name="out of the zone" pose="clear"/>
      <ReleaseZone name="give the zone back" zone="pick"/>
      <SetDigitalOutput name="placed off" signal="digital_out1" value="false"/>
    </Sequence>
  </BehaviorTree>
</root>
