<?xml version="1.0" encoding="UTF-8"?>
<!-- The daemon's lifecycle test station (see gated.toml): each acting state waits for digital_in7. -->
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <WaitForDigitalInput name="execute gate" signal="digital_in6" level="true"/>
  </BehaviorTree>
  <BehaviorTree ID="StartingTree">
    <WaitForDigitalInput name="starting gate" signal="digital_in7" level="true"/>
  </BehaviorTree>
  <BehaviorTree ID="StoppingTree">
    <WaitForDigitalInput name="stopping gate" signal="digital_in7" level="true"/>
  </BehaviorTree>
  <BehaviorTree ID="AbortingTree">
    <WaitForDigitalInput name="aborting gate" signal="digital_in7" level="true"/>
  </BehaviorTree>
  <BehaviorTree ID="HoldingTree">
    <WaitForDigitalInput name="holding gate" signal="digital_in7" level="true"/>
  </BehaviorTree>
  <BehaviorTree ID="UnholdingTree">
    <WaitForDigitalInput name="unholding gate" signal="digital_in7" level="true"/>
  </BehaviorTree>
  <BehaviorTree ID="SuspendingTree">
    <WaitForDigitalInput name="suspending gate" signal="digital_in7" level="true"/>
  </BehaviorTree>
  <BehaviorTree ID="UnsuspendingTree">
    <WaitForDigitalInput name="unsuspending gate" signal="digital_in7" level="true"/>
  </BehaviorTree>
  <BehaviorTree ID="ResettingTree">
    <WaitForDigitalInput name="resetting gate" signal="digital_in7" level="true"/>
  </BehaviorTree>
  <BehaviorTree ID="ClearingTree">
    <WaitForDigitalInput name="clearing gate" signal="digital_in7" level="true"/>
  </BehaviorTree>
  <BehaviorTree ID="CompletingTree">
    <WaitForDigitalInput name="completing gate" signal="digital_in7" level="true"/>
  </BehaviorTree>
</root>
