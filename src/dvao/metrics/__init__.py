"""dvao.metrics"""
